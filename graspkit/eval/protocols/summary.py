"""The metrics of protocol records (:func:`summarize`, what :mod:`graspkit.eval.report` tabulates)
and how often the analytic check agrees with the physics (:func:`analytic_agreement`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from graspkit.eval.protocols.config import CHALLENGING, STYLE_SPLITS


def _rate(successes: int, trials: int) -> dict[str, Any]:
    return {"successes": int(successes), "trials": int(trials), "rate": successes / trials if trials else None}


def summarize(single: Sequence[Mapping[str, Any]], clutter: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The metrics of protocol records (what :mod:`graspkit.eval.report` tabulates).

    Returns:
        ``{"single": {"objects": [...], "groups": {...}}, "clutter": {"groups": {...}},
        "analytic_vs_physics": {...}}``; rates are successes / trials (missing trials included),
        ``None`` where a group is empty. Group keys: ``overall``, ``familiar``, ``unfamiliar``,
        ``seen``, ``unseen``, ``familiar/seen`` ..., ``material/<class>``, ``challenging``
        (reflective + transparent), ``material/<class>/<style split>`` and
        ``material/<class>/<object split>`` (``challenging/...`` likewise); clutter: one per size
        and ``overall`` with the mean completion rate and the grasp success rate.
    """
    objects: dict[str, dict[str, Any]] = {}
    groups: dict[str, list[int]] = {}

    def add(key: str, s: int, n: int) -> None:
        acc = groups.setdefault(key, [0, 0])
        acc[0] += s
        acc[1] += n

    for r in single:
        s, n = int(r["successes"]), len(r["trials"])
        o = objects.setdefault(r["object"], {"object": r["object"], "family": r["family"], "material": r["material"],
                                             "object_split": r["object_split"], "_acc": {}})  # fmt: skip
        acc = o["_acc"].setdefault(r["style_split"], [0, 0])
        acc[0] += s
        acc[1] += n
        split, style, mat = r["object_split"], r["style_split"], r["material"]
        keys = ["overall", split, style, f"{split}/{style}", f"material/{mat}", f"material/{mat}/{style}",
                f"material/{mat}/{split}"]  # fmt: skip
        if mat in CHALLENGING:
            keys += ["challenging", f"challenging/{style}", f"challenging/{split}"]
        for k in keys:
            add(k, s, n)
    obj_rows = []
    for o in objects.values():
        acc = o.pop("_acc")
        row = dict(o)
        for style in STYLE_SPLITS:
            if style in acc:
                row[style] = _rate(*acc[style])
        row["all"] = _rate(sum(a[0] for a in acc.values()), sum(a[1] for a in acc.values()))
        obj_rows.append(row)
    clutter_groups: dict[str, Any] = {}
    for key in sorted({str(r["size"]) for r in clutter}, key=int) + (["overall"] if clutter else []):
        rs = [r for r in clutter if key == "overall" or str(r["size"]) == key]
        n_att = sum(int(r["n_attempts"]) for r in rs)
        succ = sum(int(r["successes"]) for r in rs)
        clutter_groups[key] = {
            "rounds": len(rs),
            "removed": sum(int(r["removed"]) for r in rs),
            "initial": sum(int(r["initial"]) for r in rs),
            "completion_rate": float(np.mean([r["completion"] for r in rs])),
            "attempts": n_att,
            "grasp_success_rate": succ / n_att if n_att else None,
            "ends": {e: sum(r["end"] == e for r in rs) for e in sorted({r["end"] for r in rs})},
        }
    return {
        "single": {"objects": obj_rows, "groups": {k: _rate(*v) for k, v in groups.items()}},
        "clutter": {"groups": clutter_groups},
        "analytic_vs_physics": analytic_agreement(single, clutter),
    }


def analytic_agreement(single: Sequence[Mapping[str, Any]], clutter: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts of executed grasps by (analytic force closure, physics success); missing trials and
    grasps without an analytic check are not counted."""
    trials = [t for r in single for t in r["trials"]]
    trials += [a["trial"] for r in clutter for a in r["attempts"] if a.get("trial") is not None]
    c = {"both": 0, "physics_only": 0, "analytic_only": 0, "neither": 0}
    for t in trials:
        if t["analytic"] is None:
            continue
        fc, ok = t["analytic"]["force_closure"], t["success"]
        c["both" if fc and ok else "physics_only" if ok else "analytic_only" if fc else "neither"] += 1
    n = sum(c.values())
    return {**c, "checked": n, "agreement": (c["both"] + c["neither"]) / n if n else None}
