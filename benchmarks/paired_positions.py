"""The single-object difference of two ``graspkit evaluate`` jobs, paired by position.

    python benchmarks/paired_positions.py <A>/results.json <B>/results.json [--material transparent]

Two jobs of the same protocol and seed meet the same scenes, so their outcomes pair over the
(object, style split, position) cells: this prints B - A as the mean per-cell difference of the
success rate with a paired bootstrap 95 % interval, the cells where B is better / worse / equal,
and the Wilcoxon signed-rank p (:func:`graspkit.eval.report.paired_positions`). Wilson intervals
of the two pooled rates overlap even where one method wins at twice as many positions as it loses;
the paired test is the one to read for "is B better than A on these scenes". ``--material``
(repeatable) pairs only the positions of objects of those material classes, ``--object-split``
(``familiar``: the families the models were trained on; ``unfamiliar``: the held-out families)
those of that object split.
"""

from __future__ import annotations

import argparse

from graspkit.eval.report import load_results, paired_positions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--bootstrap", type=int, default=10_000)
    ap.add_argument(
        "--material",
        action="append",
        default=None,
        help="pair only this material class's positions (normal, reflective, transparent); repeatable",
    )
    ap.add_argument("--object-split", action="append", default=None, choices=("familiar", "unfamiliar"),
                    help="pair only the positions of objects of this split; repeatable")  # fmt: skip
    args = ap.parse_args()
    r = paired_positions(load_results(args.a), load_results(args.b), n_bootstrap=args.bootstrap, names=(args.a, args.b),
                         materials=args.material, object_splits=args.object_split)  # fmt: skip
    lo, hi = r["ci95"]
    p = "-" if r["wilcoxon_p"] is None else f"{r['wilcoxon_p']:.3g}"
    print("| A | B | positions | A rate | B rate | B - A (points) | 95 % paired bootstrap | better / worse / equal "
          "| Wilcoxon p |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| {args.a} | {args.b} | {r['n']} | {100 * r['rate_a']:.1f} | {100 * r['rate_b']:.1f} | "
          f"{100 * r['mean_difference']:+.1f} | {100 * lo:+.1f} to {100 * hi:+.1f} | "
          f"{r['better']} / {r['worse']} / {r['equal']} | {p} |")  # fmt: skip


if __name__ == "__main__":
    main()
