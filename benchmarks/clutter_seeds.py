"""Clutter completion pooled over several library seeds, and two methods paired by round.

    python benchmarks/clutter_seeds.py A=runs/a_s0,runs/a_s17 B=runs/b_s0,runs/b_s17 [--paired A B]

Each ``label=dir,dir,...`` names ``graspkit evaluate`` jobs of the clutter protocol (one per seed;
each dir holds ``results.json``). The default protocol's 12 rounds remove 54 objects at most, so
one seed's completion rate moves by 10-20 points between seeds for the same method (README,
"Clutter removal"); pooling seeds narrows it. Prints per label the objects removed per job, the
pooled completion with a Wilson 95 % interval over objects (rounds are not independent objects:
read it as a rough interval), and with ``--paired A B`` the mean per-round difference B - A of
objects removed over the rounds both labels ran on the same scenes (same seed, size, scene, round), with
a paired bootstrap 95 % interval and the Wilcoxon signed-rank p
(:func:`graspkit.eval.report.paired_differences`).
"""

from __future__ import annotations

import argparse

from graspkit.eval.report import load_results, paired_differences, wilson_interval


def rounds_of(dirs: list[str]) -> dict[tuple[int, int, int, int], tuple[int, int]]:
    """``(seed, size, scene, round) -> (removed, initial)`` of every clutter round in the jobs ``dirs``."""
    out: dict[tuple[int, int, int, int], tuple[int, int]] = {}
    for d in dirs:
        r = load_results(f"{d}/results.json")
        seed = int(r["config"]["seed"])
        if not r.get("clutter"):
            raise SystemExit(f"{d}: no clutter rounds in results.json")
        for rd in r["clutter"]:
            key = (seed, int(rd["size"]), int(rd["scene"]), int(rd["round"]))
            if key in out:
                raise SystemExit(f"{d}: seed {seed} appears twice under one label")
            out[key] = (int(rd["removed"]), int(rd["initial"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("groups", nargs="+", help="label=dir,dir,...")
    ap.add_argument("--paired", nargs=2, metavar=("A", "B"))
    ap.add_argument("--bootstrap", type=int, default=10_000)
    args = ap.parse_args()
    labels: dict[str, dict[tuple[int, int, int, int], tuple[int, int]]] = {}
    print("| method | removed per job | pooled completion | 95 % Wilson |")
    print("|---|---|---|---|")
    for g in args.groups:
        label, _, dirs = g.partition("=")
        if not dirs:
            raise SystemExit(f"{g!r}: expected label=dir,dir,...")
        rounds = rounds_of(dirs.split(","))
        labels[label] = rounds
        per_seed: dict[int, int] = {}
        for (seed, _, _, _), (removed, _) in rounds.items():
            per_seed[seed] = per_seed.get(seed, 0) + removed
        removed = sum(v[0] for v in rounds.values())
        initial = sum(v[1] for v in rounds.values())
        lo, hi = wilson_interval(removed, initial)
        jobs = ", ".join(f"{per_seed[s]} (seed {s})" for s in sorted(per_seed))
        print(f"| {label} | {jobs} | {removed}/{initial} = {100 * removed / initial:.1f} % | "
              f"{100 * lo:.1f}-{100 * hi:.1f} |")  # fmt: skip
    if args.paired:
        a, b = (labels[x] for x in args.paired)
        keys = sorted(set(a) & set(b))
        if not keys:
            raise SystemExit("--paired: the two labels share no (seed, size, scene, round)")
        r = paired_differences([b[k][0] - a[k][0] for k in keys], n_bootstrap=args.bootstrap)
        lo, hi = r["ci95"]
        p = "-" if r["wilcoxon_p"] is None else f"{r['wilcoxon_p']:.3g}"
        print(f"\n{args.paired[1]} - {args.paired[0]}: {r['mean_difference']:+.2f} objects per round over {r['n']} "
              f"rounds (paired bootstrap 95 %: {lo:+.2f} to {hi:+.2f}); better / worse / equal "
              f"{r['better']} / {r['worse']} / {r['equal']}; Wilcoxon p {p}")  # fmt: skip


if __name__ == "__main__":
    main()
