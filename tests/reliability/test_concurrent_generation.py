"""Concurrent generators into one ``output_dir``, with real processes (issue 12, finding 3).

Each process is a real ``generate_dataset`` run (``fake_generator.py``: only the scene synthesis is
replaced by a millisecond synthetic scene); locks, resume checks, the writer and the clean-up are
the real ones.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import graspkit.data.format as fmt
from graspkit.data.scene_lock import held_elsewhere

DRIVER = Path(__file__).with_name("fake_generator.py")


def _start(out: Path, first: int, n: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(DRIVER), str(out), str(first), str(n), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"driver exited early ({proc.returncode}): {proc.stderr.read().decode()}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} did not appear")
        time.sleep(0.02)


def _finish(proc: subprocess.Popen, timeout: float = 180.0) -> None:
    _, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err.decode()


def _temporaries(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.name.startswith(".scene_"))


def _all_verified(root: Path, ids) -> None:
    for sid in ids:
        assert fmt.check_scene(fmt.scene_path(root, sid), verify=True) is None, sid


def test_a_second_generator_leaves_a_live_writers_temporary_alone(tmp_path):
    """Regression: generate_dataset's start-up clean-up deleted a live writer's temporary, and the
    first process then crashed. Now B's clean-up skips A's temporary (A holds the scene's lock), B
    waits for scene 0, finds it finished and skips it; both succeed and every scene verifies."""
    out = tmp_path / "ds"
    ready, hold = tmp_path / "ready", tmp_path / "hold"
    sa, sb = tmp_path / "a.json", tmp_path / "b.json"
    a = _start(out, 0, 1, "--ready-file", str(ready), "--hold-file", str(hold), "--summary", str(sa))
    try:
        _wait_for(ready, a)
        (tmp,) = _temporaries(out)
        assert tmp.name.startswith(".scene_000000.tmp-") and held_elsewhere(out, "scene_000000")
        assert fmt.clean_stale_temporaries(out) == []  # this process: A's temporary is live
        b = _start(out, 0, 3, "--summary", str(sb))
        time.sleep(1.0)  # B has started up (and run its clean-up) and waits for scene 0's lock
        assert tmp.is_dir(), "the second generator removed the live writer's temporary"
        hold.write_text("go")
        _finish(a)
        _finish(b)
    finally:
        for p in (a,):
            if p.poll() is None:
                p.kill()
    assert json.loads(sa.read_text()) == {"written": [0], "repaired": [], "skipped": []}
    assert json.loads(sb.read_text()) == {"written": [1, 2], "repaired": [], "skipped": [0]}
    _all_verified(out, range(3))
    assert _temporaries(out) == []


def test_a_killed_writers_temporary_is_removed_and_its_scene_regenerated(tmp_path):
    """SIGKILL while a temporary exists: the lock dies with the process, so the next clean-up (or
    the next writer of that scene) removes the temporary and the scene is written completely."""
    out = tmp_path / "ds"
    ready, hold = tmp_path / "ready", tmp_path / "never"
    a = _start(out, 0, 2, "--ready-file", str(ready), "--hold-file", str(hold))
    _wait_for(ready, a)
    os.kill(a.pid, signal.SIGKILL)
    a.wait(timeout=60)
    (tmp,) = _temporaries(out)
    assert not held_elsewhere(out, "scene_000000")  # the kernel released the dead writer's lock
    assert fmt.clean_stale_temporaries(out) == [tmp]
    b = _start(out, 0, 2, "--summary", str(tmp_path / "b.json"))
    _finish(b)
    assert json.loads((tmp_path / "b.json").read_text())["written"] == [0, 1]
    _all_verified(out, range(2))


@pytest.mark.slow
def test_three_generators_over_the_same_ids(tmp_path):
    """Three processes over the same 8 scene ids at once: each scene is written exactly once (the
    others wait for its lock, then skip it), all verify, no temporary is left."""
    out = tmp_path / "ds"
    procs = [_start(out, 0, 8, "--summary", str(tmp_path / f"{k}.json")) for k in range(3)]
    for p in procs:
        _finish(p)
    summaries = [json.loads((tmp_path / f"{k}.json").read_text()) for k in range(3)]
    written = sorted(sid for s in summaries for sid in s["written"])
    assert written == list(range(8))
    for s in summaries:
        assert sorted(s["written"] + s["skipped"]) == list(range(8)) and s["repaired"] == []
    _all_verified(out, range(8))
    assert _temporaries(out) == []


def test_locks_are_reentrant_and_guard_this_processs_own_temporaries(tmp_path):
    from graspkit.data.scene_lock import held_here, scene_lock

    root = tmp_path / "ds"
    root.mkdir()
    own = root / ".scene_000004.tmp-1-abcd"
    own.mkdir()
    with scene_lock(root, "scene_000004") as got:
        assert got and held_here(root, "scene_000004") and not held_elsewhere(root, "scene_000004")
        with scene_lock(root, "scene_000004", blocking=False) as again:  # re-entrant, no deadlock
            assert again
        assert held_here(root, "scene_000004")  # the inner release kept the outer hold
        assert fmt.clean_stale_temporaries(root) == []  # this process is writing it
    assert not held_here(root, "scene_000004")
    assert fmt.clean_stale_temporaries(root) == [own]
