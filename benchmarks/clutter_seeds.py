"""Clutter completion pooled over several library seeds, and two methods paired by round.

    python benchmarks/clutter_seeds.py A=runs/a_s0,runs/a_s17 B=runs/b_s0,runs/b_s17 [--paired A B]

Each ``label=dir,dir,...`` names ``graspkit evaluate`` jobs of the clutter protocol (one per seed;
each dir holds ``results.json``). An entry may be a glob (quote it for the shell:
``'ds=runs/ms/ds31_s*'``): it stands for every matching directory that holds a ``results.json``, in
sorted order, and one that matches none is refused (:func:`expand_dirs`). The default protocol's 12
rounds remove 54 objects at most, so one seed's completion rate moves by 10-20 points between seeds
for the same method (README, "Clutter removal"); pooling seeds narrows it. Prints per label the
objects removed per job, the pooled completion with a Wilson 95 % interval over objects (rounds are
not independent objects: read it as a rough interval), and with ``--paired A B`` the mean per-round
difference B - A of objects removed over the rounds both labels ran on the same scenes (same seed,
size, scene, round), with a paired bootstrap 95 % interval and the Wilcoxon signed-rank p
(:func:`graspkit.eval.report.paired_differences`).

``--attempts`` also prints, per label, where the executed grasps succeed and fail: the success of
the attempts of a round by context (``first``: the round's first attempt, on the whole pile;
``after removal`` / ``after failure``: the attempt after a successful / failed one, on the
resettled scene), by the target's family and material class (the object the executed grasp was
judged against, ``target_name``), and the outcomes of the failed ones (``no contact``,
``collision on approach``, ...). Attempts without a grasp (``no grasp found``) end a round; they
are counted apart, never as an executed grasp.
"""

from __future__ import annotations

import argparse
import glob
from collections import Counter
from pathlib import Path
from typing import Any

from graspkit.eval.report import load_results, paired_differences, wilson_interval


def expand_dirs(spec: str) -> list[str]:
    """The job directories of one ``dir,dir,...`` list: each entry as given, or, where it has a glob
    character (``*``, ``?``, ``[``), every match that holds a ``results.json``, sorted.

    Raises:
        SystemExit: an empty entry, or a glob that matches no job directory.
    """
    dirs: list[str] = []
    for part in spec.split(","):
        if not part:
            raise SystemExit(f"{spec!r}: an empty entry in the comma-separated list")
        if glob.has_magic(part):
            found = sorted(d for d in glob.glob(part) if (Path(d) / "results.json").is_file())
            if not found:
                raise SystemExit(f"{part!r}: the glob matches no directory with a results.json")
            dirs.extend(found)
        else:
            dirs.append(part)
    return dirs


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


CONTEXTS = ("first", "after removal", "after failure")
"""The contexts of an executed clutter attempt (:func:`attempt_records`), in table order."""


def attempt_records(dirs: list[str]) -> tuple[list[dict[str, Any]], int]:
    """The executed attempts of every clutter round in the jobs ``dirs``, and the count of attempts
    that found no grasp.

    Returns:
        ``(records, n_without_grasp)``: one dict per executed attempt, ``context`` (one of
        :data:`CONTEXTS`: the previous attempt of its round, none for the first), ``family`` and
        ``material`` of its target (from the round's ``objects``), ``outcome`` and ``success``.
    """
    out: list[dict[str, Any]] = []
    without = 0
    for d in dirs:
        r = load_results(f"{d}/results.json")
        if not r.get("clutter"):
            raise SystemExit(f"{d}: no clutter rounds in results.json")
        for rd in r["clutter"]:
            objects = {o["name"]: o for o in rd.get("objects", ())}
            context = CONTEXTS[0]
            for i, a in enumerate(rd["attempts"]):
                t = a["trial"]
                if t is None:
                    without += 1
                    continue
                name = t.get("target_name")
                if name not in objects:
                    raise SystemExit(f"{d}: round {rd.get('round')} attempt {i}: target {name!r} is not one of the "
                                     f"round's objects {sorted(objects)}")  # fmt: skip
                out.append({"context": context, "family": objects[name]["family"],
                            "material": objects[name]["material"], "outcome": t["outcome"],
                            "success": bool(t["success"])})  # fmt: skip
                context = CONTEXTS[1] if t["success"] else CONTEXTS[2]
    return out, without


def attempt_table(label: str, records: list[dict[str, Any]], without: int) -> str:
    """Markdown: the success of ``records`` (:func:`attempt_records`) by context, target family and
    material (``successes / attempts = %``), and the failed ones' outcomes."""
    lines = [f"\n{label}: {len(records)} executed attempts, {without} without a grasp", "",
             "| group | value | successes / attempts | success |", "|---|---|---|---|"]  # fmt: skip
    for key, order in (("context", CONTEXTS), ("family", None), ("material", None)):
        values = order or sorted({r[key] for r in records})
        for v in values:
            sel = [r["success"] for r in records if r[key] == v]
            if sel:
                lines.append(f"| {key} | {v} | {sum(sel)} / {len(sel)} | {100 * sum(sel) / len(sel):.1f} % |")
    failed = Counter(r["outcome"] for r in records if not r["success"])
    for outcome, n in failed.most_common():
        lines.append(f"| failure | {outcome} | {n} of {len(records)} | {100 * n / max(len(records), 1):.1f} % |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("groups", nargs="+", help="label=dir,dir,...")
    ap.add_argument("--paired", nargs=2, metavar=("A", "B"))
    ap.add_argument("--bootstrap", type=int, default=10_000)
    ap.add_argument("--attempts", action="store_true", help="also the executed attempts' success by context, "
                    "target family and material, and the failures' outcomes")  # fmt: skip
    args = ap.parse_args()
    labels: dict[str, dict[tuple[int, int, int, int], tuple[int, int]]] = {}
    label_dirs: dict[str, list[str]] = {}
    print("| method | removed per job | pooled completion | 95 % Wilson |")
    print("|---|---|---|---|")
    for g in args.groups:
        label, _, dirs = g.partition("=")
        if not dirs:
            raise SystemExit(f"{g!r}: expected label=dir,dir,...")
        jobs_dirs = expand_dirs(dirs)
        rounds = rounds_of(jobs_dirs)
        labels[label] = rounds
        label_dirs[label] = jobs_dirs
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
    if args.attempts:
        for label, dirs in label_dirs.items():
            print(attempt_table(label, *attempt_records(dirs)))


if __name__ == "__main__":
    main()
