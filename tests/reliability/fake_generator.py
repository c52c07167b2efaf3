"""A real ``graspkit.data.generate.generate_dataset`` run in its own process, with the expensive
scene synthesis (settling, rendering) replaced by :func:`graspkit.testing.synthetic_scene_data`
so a scene takes milliseconds. Everything else — locks, resume checks, repair, the writer — is
the real code. Run by the concurrency tests as a separate process:

    python fake_generator.py OUT_DIR FIRST N [--hold-file PATH --ready-file PATH] [--summary PATH]

``--ready-file`` is created once the first scene's temporary folder exists (after its first
array file is written); the writer then waits until ``--hold-file`` exists, so a test can act
while this process has a live temporary (or kill it there).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import graspkit.data.format.writer as writer
import graspkit.data.generate as gen
from graspkit.testing import synthetic_scene_data


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("output_dir")
    ap.add_argument("first", type=int)
    ap.add_argument("n", type=int)
    ap.add_argument("--ready-file")
    ap.add_argument("--hold-file")
    ap.add_argument("--summary")
    ns = ap.parse_args()

    gen.generate_scene = lambda cfg, scene_id, stats=None: synthetic_scene_data(scene_id, n_views=1)
    if ns.ready_file:
        real = writer.atomic_save_npz
        state = {"held": False}

        def holding(path, **arrays):
            out = real(path, **arrays)
            if not state["held"]:
                state["held"] = True
                Path(ns.ready_file).write_text(str(path))
                deadline = time.monotonic() + 120
                while not Path(ns.hold_file).exists() and time.monotonic() < deadline:
                    time.sleep(0.02)
            return out

        writer.atomic_save_npz = holding
    cfg = gen.GenerateConfig(output_dir=ns.output_dir, first_scene=ns.first, n_scenes=ns.n, progress=False)
    summary = gen.generate_dataset(cfg)
    if ns.summary:
        Path(ns.summary).write_text(json.dumps({k: summary[k] for k in ("written", "repaired", "skipped")}))


if __name__ == "__main__":
    main()
