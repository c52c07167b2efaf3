"""Where the analytic check and physics disagree, from a ``graspkit evaluate`` results.json.

    python benchmarks/analytic_agreement.py outputs/evaluate/<date>/results.json [more.json ...]

Every executed grasp carries the analytic check of :func:`graspkit.eval.quality.quality_score` (force
closure over the mu sweep, contacts, collision) next to its MuJoCo outcome. This prints the
agreement (as the report's table: force closure <-> physics success) and splits each disagreement
class by its reason: for "analytic only" (force closure, physics failed) the physics outcome and the
object family; for "physics only" (held, no force closure) whether the analytic check rejected the
grasp (collision / a jaw off the object) or found contacts without force closure.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+")
    args = ap.parse_args()
    classes: Counter = Counter()
    reasons: dict[str, Counter] = {"analytic only": Counter(), "physics only": Counter()}
    for path in args.results:
        with open(path) as f:
            doc = json.load(f)
        rows = [(r.get("family", "?"), t) for r in doc["single"] for t in r["trials"]]
        for r in doc["clutter"]:
            fam = {o["name"]: o["family"] for o in r["objects"]}
            rows += [(fam.get(a["trial"]["target_name"], "?"), a["trial"]) for a in r["attempts"] if a.get("trial")]
        for family, t in rows:
            a = t.get("analytic")
            if a is None:
                continue
            fc, ok = bool(a["force_closure"]), bool(t["success"])
            key = "both" if fc and ok else "neither" if not (fc or ok) else "analytic only" if fc else "physics only"
            classes[key] += 1
            if key == "analytic only":
                reasons[key][f"{t['outcome']} ({family})"] += 1
            elif key == "physics only":
                why = "contacts without force closure"
                if a["rejected"]:
                    why = "rejected: collision" if a["collision"] else "rejected: a jaw off the object"
                reasons[key][f"{why} ({family})"] += 1
    n = sum(classes.values())
    agree = classes["both"] + classes["neither"]
    print(f"{n} executed grasps with an analytic check: agreement {agree / max(n, 1):.1%} ({dict(classes)})")
    for key, c in reasons.items():
        print(f"{key}: {sum(c.values())}")
        for reason, k in c.most_common():
            print(f"  {k:5d}  {reason}")


if __name__ == "__main__":
    main()
