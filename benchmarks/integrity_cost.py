"""What the integrity checks cost: verified vs unverified loading of the bundled model, and the
resume check of a finished scene (cheap: manifest digest + sizes; full: every sha256).

    python benchmarks/integrity_cost.py                 # median of 5, milliseconds
    python benchmarks/integrity_cost.py --repeats 11

Scenes are synthetic (:func:`graspkit.testing.synthetic_scene_data`) at the given size, so the
figures scale with the bytes per scene; the bundled sample scene is timed too.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    ns = ap.parse_args()

    import torch
    from safetensors.torch import load

    import graspkit.data.format as fmt
    from graspkit.bundled import bundled_model_dir, bundled_scene_dir
    from graspkit.pipeline.checkpoint import WEIGHTS_FILE, load_pipeline, read_config, sha256_hex, verify_checkpoint
    from graspkit.testing import synthetic_scene_data

    torch.set_num_threads(1)
    d = bundled_model_dir("model")
    data = (d / WEIGHTS_FILE).read_bytes()
    print(f"bundled model: {len(data) / 1e6:.1f} MB of weights")
    print(f"  sha256 of the weights          {_median_ms(lambda: sha256_hex(data), ns.repeats):8.1f} ms")
    print(f"  read_config (config digest)    {_median_ms(lambda: read_config(d), ns.repeats):8.1f} ms")
    print(f"  decode the safetensors bytes   {_median_ms(lambda: load(data), ns.repeats):8.1f} ms")
    print(f"  verify_checkpoint              {_median_ms(lambda: verify_checkpoint(d), ns.repeats):8.1f} ms")
    print(f"  load_pipeline (all of it)      {_median_ms(lambda: load_pipeline(d), ns.repeats):8.1f} ms")

    H, W = ns.size
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for sid in range(3):
            fmt.write_scene(
                root, sid, synthetic_scene_data(sid, height=H, width=W, n_views=3, n_objects=3, layout="clutter")
            )
        scene = fmt.scene_path(root, 0)
        nbytes = sum(p.stat().st_size for p in scene.rglob("*") if p.is_file())
        for label, path in ((f"synthetic {W}x{H}, 3 views", scene), ("bundled sample scene", bundled_scene_dir())):
            size = sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path != scene else nbytes
            cheap = _median_ms(lambda p=path: fmt.check_scene(p), ns.repeats)
            full = _median_ms(lambda p=path: fmt.check_scene(p, verify=True), ns.repeats)
            print(f"{label} ({size / 1e6:.2f} MB): check_scene {cheap:.2f} ms, with verify=True {full:.2f} ms")


if __name__ == "__main__":
    main()
