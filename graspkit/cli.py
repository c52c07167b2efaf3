"""The ``graspkit`` command line: thin dispatch to Hydra apps and registry listings.

graspkit plugins                      # every plugin, its distribution and components
graspkit roundtrip [overrides] [-m]   # the sample grasp set through every codec
graspkit import-bop <root> --split <name> [overrides]   # BOP captures -> graspkit scenes
graspkit export-bop <scenes_root> [overrides]           # graspkit scenes -> a BOP dataset
graspkit evaluate-scenes data=<root> method=<name>      # analytic precision@k on stored scenes
graspkit checkpoint verify|stamp DIR  # check / add the sha256 digests of a saved pipeline
graspkit checkpoint half SRC DST      # copy a saved pipeline with float16 weights (stamped)
graspkit <app> --help                 # Hydra's help for an app (config groups and options)

Errors: one line on stderr and a non-zero exit (2: a graspkit error naming the bad input; 1: any
other exception). ``graspkit --debug <app> ...`` or ``GRASPKIT_DEBUG=1`` shows the traceback instead.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

USAGE = __doc__ or ""


def _roundtrip_task(cfg: Any) -> float:
    from hydra.core.hydra_config import HydraConfig

    from graspkit.apps.roundtrip import format_tables, run_roundtrip
    from graspkit.config import RoundtripConfig, validate_config
    from graspkit.io import atomic_write_json

    conf = validate_config(RoundtripConfig, cfg)
    result = run_roundtrip(conf)
    print(format_tables(result))
    if conf.output:
        from pathlib import Path

        out = Path(HydraConfig.get().runtime.output_dir) / conf.output
        atomic_write_json(out, result)
        print(f"\nwrote {out}")
    worst = [r["max_translation_m"] for r in result["roundtrip"]]
    return max(worst) if worst else 0.0


def _generate_task(cfg: Any) -> int:
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig

    from graspkit.config import validate_config
    from graspkit.data.generate import GenerateConfig, generate_dataset
    from graspkit.io import atomic_write_json

    conf = validate_config(GenerateConfig, cfg)
    summary = generate_dataset(conf)
    out = Path(HydraConfig.get().runtime.output_dir) / "generate.json"
    atomic_write_json(out, {"config": conf.model_dump(mode="json"), **summary})
    print(
        f"{conf.output_dir}: wrote {len(summary['written'])} scene(s), repaired {len(summary['repaired'])} damaged, "
        f"skipped {len(summary['skipped'])} finished; summary in {out}"
    )
    return len(summary["written"]) + len(summary["repaired"])


def _infer_task(cfg: Any) -> int:
    from graspkit.infer.app import infer_task

    return infer_task(cfg)


def _train_task(cfg: Any) -> float:
    from graspkit.train.app import train_task

    return train_task(cfg)


def _evaluate_task(cfg: Any) -> float:
    from graspkit.eval.protocols import evaluate_task

    return evaluate_task(cfg)


def _import_bop_task(cfg: Any) -> int:
    from graspkit.bop.app import import_bop_task

    return import_bop_task(cfg)


def _export_bop_task(cfg: Any) -> int:
    from graspkit.bop.app import export_bop_task

    return export_bop_task(cfg)


def _evaluate_scenes_task(cfg: Any) -> float:
    from graspkit.eval.stored import evaluate_scenes_task

    return evaluate_scenes_task(cfg)


HYDRA_APPS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "roundtrip": ("roundtrip", _roundtrip_task),
    "generate": ("generate", _generate_task),
    "train": ("train", _train_task),
    "infer": ("infer", _infer_task),
    "evaluate": ("evaluate", _evaluate_task),
    "import-bop": ("import_bop", _import_bop_task),
    "export-bop": ("export_bop", _export_bop_task),
    "evaluate-scenes": ("evaluate_scenes", _evaluate_scenes_task),
}


def _sheet(args: Sequence[str]) -> int:
    import argparse

    from graspkit.data.contact_sheet import save_contact_sheet

    ap = argparse.ArgumentParser(prog="graspkit sheet", description="contact sheet PNG of a generated scene")
    ap.add_argument("scene", help="scene folder, e.g. data/familiar_seen/scene_000000")
    ap.add_argument("--view", type=int, default=0)
    ap.add_argument("--out", default=None, help="PNG path (default: <scene>/sheet_view_<k>.png)")
    ns = ap.parse_args(list(args))
    out = ns.out or f"{ns.scene.rstrip('/')}/sheet_view_{ns.view:03d}.png"
    from graspkit.data.format import load_scene
    from graspkit.io import check_writable_dir

    load_scene(ns.scene, verify=False)  # the scene first, then where its sheet goes, before any drawing
    check_writable_dir(os.path.dirname(os.path.abspath(out)), "--out", create=False)
    save_contact_sheet(ns.scene, out, view=ns.view)
    print(out)
    return 0


def _checkpoint(args: Sequence[str]) -> int:
    import argparse

    from graspkit.pipeline.checkpoint import export_half, stamp_checkpoint, verify_checkpoint

    ap = argparse.ArgumentParser(
        prog="graspkit checkpoint",
        description="verify the sha256 digests of saved pipelines, stamp them into a directory you trust, "
        "or copy one with float16 weights (half SRC DST)",
    )
    ap.add_argument("action", choices=["verify", "stamp", "half"])
    ap.add_argument("dirs", nargs="+", help="model or checkpoint directories (config.json + weights.safetensors)")
    ns = ap.parse_args(list(args))
    if ns.action == "half":
        if len(ns.dirs) != 2:
            ap.error("half takes two directories: SRC DST")
        dest = export_half(ns.dirs[0], ns.dirs[1])
        print(f"{dest}: float16 copy of {ns.dirs[0]}, stamped")
        return 0
    for d in ns.dirs:
        digests = (verify_checkpoint if ns.action == "verify" else stamp_checkpoint)(d)
        done = "verified" if ns.action == "verify" else "stamped"
        print(f"{d}: {done} " + ", ".join(f"{name} sha256 {h[:16]}..." for name, h in digests.items()))
    return 0


def run_hydra_app(app: str, overrides: Sequence[str]) -> Any:
    """Run Hydra app ``app`` as if ``graspkit app overrides...`` had been typed."""
    from graspkit.config.hydra import run_hydra_app as run

    config_name, task = HYDRA_APPS[app]
    return run(config_name, task, overrides, prog=f"graspkit {app}")


def format_plugins() -> str:
    from graspkit.registry import get_registry

    reg = get_registry()
    lines = ["| plugin | distribution | version | slot | components |", "|---|---|---|---|---|"]
    for info in reg.plugins():
        by_slot: dict[str, list[str]] = {}
        for comp in info.components:
            by_slot.setdefault(comp.slot, []).append(comp.name)
        if not by_slot:
            lines.append(f"| {info.name} | {info.distribution} | {info.version} | - | - |")
        for slot, names in sorted(by_slot.items()):
            lines.append(
                f"| {info.name} | {info.distribution} | {info.version} | {slot} | {', '.join(sorted(names))} |"
            )
    return "\n".join(lines)


def debug_enabled() -> bool:
    """``GRASPKIT_DEBUG`` set to anything but ``""``/``0``: errors show their traceback."""
    return os.environ.get("GRASPKIT_DEBUG", "") not in ("", "0")


def error_line(cmd: str, exc: BaseException) -> str:
    """The one stderr line of a failed command: ``graspkit <cmd>: error: <message>`` (a multi-line
    message joined with ``; ``); exceptions that are not graspkit's carry their type name."""
    from graspkit.core.errors import GraspkitError

    text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or repr(exc)
    if not isinstance(exc, GraspkitError):
        text = f"{type(exc).__name__}: {text} (GRASPKIT_DEBUG=1 shows the traceback)"
    return f"graspkit {cmd}: error: {text}"


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    debug = debug_enabled()
    if args and args[0] == "--debug":
        debug, args = True, args[1:]
    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE.strip())
        print("\napps: " + ", ".join(["plugins", "sheet", "checkpoint", *HYDRA_APPS]))
        return 0
    cmd, rest = args[0], args[1:]
    from graspkit.core.errors import GraspkitError

    try:
        if cmd == "plugins":
            print(format_plugins())
            return 0
        if cmd == "sheet":
            return _sheet(rest)
        if cmd in ("import-bop", "export-bop"):
            from graspkit.bop.app import positional_overrides

            rest = positional_overrides(cmd, rest)
        if cmd == "checkpoint":
            return _checkpoint(rest)
        if cmd in HYDRA_APPS:
            run_hydra_app(cmd, rest)
            return 0
    except Exception as exc:
        if debug:
            raise
        print(error_line(cmd, exc), file=sys.stderr)
        return 2 if isinstance(exc, GraspkitError) else 1
    print(
        f"graspkit: unknown command {cmd!r}; commands: {', '.join(['plugins', 'sheet', 'checkpoint', *HYDRA_APPS])}",
        file=sys.stderr,
    )
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
