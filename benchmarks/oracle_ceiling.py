"""Success rates with 95 % Wilson intervals per family, material class and protocol from
``graspkit evaluate`` results.json files (e.g. the oracle's on several seeds).

    python benchmarks/oracle_ceiling.py outputs/evaluate/<a>/results.json outputs/evaluate/<b>/results.json

Prints one row per file (seed) and a pooled row: single-object success (successes / trials, missing
grasps counted as failures) overall, per material class and per family, and the clutter completion
(removed / initial objects); each with its Wilson interval (:func:`graspkit.eval.report.wilson_interval`).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

from graspkit.eval.report import wilson_interval


def _fmt(s: int, n: int) -> str:
    if not n:
        return "-"
    lo, hi = wilson_interval(s, n)
    return f"{100 * s / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] ({s}/{n})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+")
    args = ap.parse_args()
    pooled: dict[str, Counter] = {}
    for path in args.results:
        with open(path) as f:
            doc = json.load(f)
        acc: dict[str, Counter] = {}
        for r in doc["single"]:
            s, n = int(r["successes"]), len(r["trials"])
            for key in ("single: all", f"material: {r['material']}", f"family: {r['family']}"):
                acc.setdefault(key, Counter()).update({"s": s, "n": n})
        for r in doc["clutter"]:
            acc.setdefault("clutter: removed / initial", Counter()).update({"s": r["removed"], "n": r["initial"]})
            acc.setdefault("clutter: grasp successes / attempts", Counter()).update(
                {"s": r["successes"], "n": r["n_attempts"]}
            )
        misses = Counter(t["outcome"] for r in doc["single"] for t in r["trials"] if not t["success"])
        print(f"\n## {path} (seed {doc['config']['seed']}, {doc['method']['name']})")
        for key in sorted(acc):
            print(f"  {key:40s} {_fmt(acc[key]['s'], acc[key]['n'])}")
            pooled.setdefault(key, Counter()).update(acc[key])
        print(f"  single-object failures by outcome: {dict(misses)}")
    if len(args.results) > 1:
        print("\n## pooled")
        for key in sorted(pooled):
            print(f"  {key:40s} {_fmt(pooled[key]['s'], pooled[key]['n'])}")


if __name__ == "__main__":
    main()
