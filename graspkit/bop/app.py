"""The ``graspkit import-bop`` and ``graspkit export-bop`` Hydra tasks (thin: validate, run, summarise)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from graspkit.core.errors import ConfigError

__all__ = ["export_bop_task", "import_bop_task", "positional_overrides"]

_POSITIONAL = {"import-bop": ("root", {"--split": "split"}), "export-bop": ("scenes_root", {"--split": "split"})}


def positional_overrides(app: str, args: Sequence[str]) -> list[str]:
    """``graspkit import-bop <root> --split <name> k=v ...`` -> Hydra overrides ``root=<root> split=<name> k=v ...``
    (``export-bop <scenes_root>`` likewise); other arguments pass through unchanged.

    Raises:
        ConfigError: two positional paths, or a flag without its value.
    """
    positional_key, flags = _POSITIONAL[app]
    out: list[str] = []
    seen_positional = False
    it = iter(args)
    for a in it:
        flag, eq, value = a.partition("=")
        if flag in flags:
            if not eq:
                value = next(it, "")
                if not value:
                    raise ConfigError(f"graspkit {app}: {flag} needs a value")
            out.append(f"{flags[flag]}={value}")
        elif not a.startswith("-") and "=" not in a:
            if seen_positional:
                raise ConfigError(f"graspkit {app}: one positional path expected, got a second one {a!r}")
            seen_positional = True
            out.append(f"{positional_key}={a}")
        else:
            out.append(a)
    return out


def _summary_path(name: str) -> Path | None:
    from graspkit.config.hydra import hydra_output_dir

    out = hydra_output_dir()
    return None if out is None else out / name


def import_bop_task(cfg: Any) -> int:
    """Validate :class:`~graspkit.bop.importer.ImportBopConfig`, import, write ``import_bop.json``."""
    from graspkit.bop.importer import ImportBopConfig, import_bop
    from graspkit.config import validate_config
    from graspkit.io import atomic_write_json

    conf = validate_config(ImportBopConfig, cfg)
    summary = import_bop(conf)
    path = _summary_path("import_bop.json")
    if path is not None:
        atomic_write_json(path, {"config": conf.model_dump(mode="json"), **summary})
    refused = f", refused {len(summary['refused'])} (objects without a model)" if summary["refused"] else ""
    print(f"{conf.output_dir}: imported {len(summary['written'])} image(s), skipped {len(summary['skipped'])} finished"
          f"{refused}" + (f"; summary in {path}" if path else ""))  # fmt: skip
    return len(summary["written"])


def export_bop_task(cfg: Any) -> int:
    """Validate :class:`~graspkit.bop.exporter.ExportBopConfig`, export, write ``export_bop.json``."""
    from graspkit.bop.exporter import ExportBopConfig, export_bop
    from graspkit.config import validate_config
    from graspkit.io import atomic_write_json

    conf = validate_config(ExportBopConfig, cfg)
    summary = export_bop(conf)
    path = _summary_path("export_bop.json")
    if path is not None:
        atomic_write_json(path, {"config": conf.model_dump(mode="json"), **summary})
    print(f"{conf.output_dir}: exported {len(summary['written'])} scene(s) to split {conf.split!r}, "
          f"skipped {len(summary['skipped'])}")  # fmt: skip
    return len(summary["written"])
