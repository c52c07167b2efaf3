"""The math core and the codecs work with torch absent (torch import blocked in a subprocess)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

BLOCK_TORCH = textwrap.dedent(
    """
    import sys

    class _BlockTorch:
        BLOCKED = ("torch", "torchvision", "timm")

        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in self.BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)")
            return None

    sys.meta_path.insert(0, _BlockTorch())
    """
)

SCRIPT = textwrap.dedent(
    """
    import numpy as np
    import graspkit
    from graspkit.core.errors import MissingDependencyError
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    reps = graspkit.list_representations()
    assert {"contact_graspnet", "l2g", "monograsp"} <= set(reps), reps
    ctx = tabletop_context()
    g = random_tabletop_grasps(64, np.random.default_rng(0), ctx, frame="base")
    for name in reps:
        rep = graspkit.get_representation(name)
        fields = rep.encode(g, ctx)
        assert all(isinstance(v, np.ndarray) for v in fields.values()), name
        back = ctx.grasps_in(rep.decode(fields, ctx), "base", "test")
        dt, dr, dw = graspkit.grasp_pose_errors(g, back, symmetric=False)
        assert dt.max() < 1e-9 and dr.max() < 1e-6 and dw.max() < 1e-12, name
        for other in reps:
            graspkit.convert(fields, name, other, ctx)
    reg = graspkit.get_registry()
    for slot in reg.slots:
        reg.names(slot)
    from graspkit.cli import format_plugins

    assert "dwa" in format_plugins()
    try:
        reg.create("head", "dwa")
    except MissingDependencyError as exc:
        assert "head 'dwa'" in str(exc) and "torch" in str(exc), exc
    else:
        raise AssertionError("building a torch component without torch did not raise")
    leaked = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "torchvision", "timm"))
    assert not leaked, leaked
    print("TORCH-FREE OK", reps)
    """
)


def test_core_codecs_and_registry_without_torch():
    proc = subprocess.run(
        [sys.executable, "-c", BLOCK_TORCH + SCRIPT], capture_output=True, text=True, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "TORCH-FREE OK" in proc.stdout


def test_the_blocker_blocks():
    """The subprocess set-up really makes torch unimportable (else the test above proves nothing)."""
    code = BLOCK_TORCH + "import torch\n"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode != 0 and "blocked by the test" in proc.stderr
