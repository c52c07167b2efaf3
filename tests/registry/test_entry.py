"""``python -m graspkit`` and ``graspkit.__version__``."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys

import graspkit


def test_version_comes_from_the_package_metadata():
    assert graspkit.__version__ == importlib.metadata.version("graspkit")


def test_python_dash_m_runs_the_cli():
    proc = subprocess.run(
        [sys.executable, "-m", "graspkit", "plugins"], capture_output=True, text=True, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert "| graspkit.builtin.heads | graspkit |" in proc.stdout and "monograsp" in proc.stdout
