"""Saved pipelines (model and checkpoint directories): writing, verifying, loading.

Inference and evaluation load pipelines through this module; training (``graspkit.train``) writes
them through it too and adds its resumable checkpoints on top (:mod:`graspkit.train.checkpoint`,
which re-exports everything here under the old names).

A model directory::

    <dir>/
      weights.safetensors   every pipeline weight, keys prefixed by component
                            ("detector.", "normal_source.", "head.")
      config.json           {"format": "graspkit-pipeline", "version": 1,
                             "pipeline": PipelineConfig, ["train": TrainConfig,]
                             "integrity": {"algorithm": "sha256",
                                           "files": {"weights.safetensors": <hex>, ...},
                                           "config": <hex>}}
      (state.pt)            a training checkpoint's optimizer/RNG state, listed in "files" too

Integrity: ``integrity.files`` holds the sha256 of every other file of the directory, and
``integrity.config`` the sha256 of the config document itself without its ``integrity`` key, in
the canonical form :func:`canonical_json` (sorted keys, no whitespace). :func:`load_pipeline`
checks both before anything is built: a flipped bit, a truncated file or an edited option is a
:class:`CheckpointError` naming the file. A directory without ``integrity`` (written before
graspkit stamped them, or by hand) is refused as well; :func:`stamp_checkpoint` (CLI:
``graspkit checkpoint stamp <dir>``) adds the digests to a directory you trust, and
``graspkit checkpoint verify <dir>`` checks one.

Every failure of loading is a :class:`CheckpointError` (a missing or unreadable file, a digest
mismatch, a config of another format, weights that do not fit, a saved config naming components
that are not registered now) that names the file.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from graspkit.core.errors import ConfigError, GraspkitError
from graspkit.io import atomic_write_bytes, atomic_write_json

__all__ = [
    "CONFIG_FILE",
    "FORMAT",
    "INTEGRITY_KEY",
    "VERSION",
    "WEIGHTS_FILE",
    "CheckpointConfigError",
    "CheckpointError",
    "canonical_json",
    "config_document",
    "load_pipeline",
    "load_state_dict_strict",
    "load_weights",
    "read_config",
    "resolve_model_dir",
    "save_model",
    "save_weights",
    "stamp_checkpoint",
    "verify_checkpoint",
]

WEIGHTS_FILE = "weights.safetensors"
CONFIG_FILE = "config.json"
STATE_FILE = "state.pt"
LATEST_FILE = "latest.json"
MODEL_DIR = "model"
CHECKPOINT_DIR = "checkpoints"
FORMAT = "graspkit-pipeline"
VERSION = 1
INTEGRITY_KEY = "integrity"
STAMP_HINT = "if you trust the directory, add the digests with `graspkit checkpoint stamp {dir}`"


class CheckpointError(GraspkitError, ValueError):
    """A checkpoint or model directory is missing, incomplete, corrupt (a digest mismatch) or does
    not fit the pipeline. The message names the file."""


class CheckpointConfigError(CheckpointError, ConfigError):
    """The saved pipeline config of a checkpoint is not valid now (e.g. it names a component no
    installed plugin registers). Both a :class:`CheckpointError` and a :class:`ConfigError`."""


# ----------------------------------------------------------------------------------- digests
def sha256_hex(data: bytes) -> str:
    """The sha256 of ``data`` as 64 lowercase hex digits."""
    return hashlib.sha256(data).hexdigest()


def canonical_json(doc: Mapping[str, Any]) -> bytes:
    """``doc`` without its ``integrity`` key as canonical JSON bytes (sorted keys, no whitespace,
    no NaN): what ``integrity.config`` is the sha256 of. JSON floats round-trip exactly, so a
    config read back from disk gives the same bytes."""
    body = {k: v for k, v in doc.items() if k != INTEGRITY_KEY}
    try:
        return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"config document is not plain JSON ({exc})") from exc


def _integrity(doc: Mapping[str, Any], files: Mapping[str, bytes]) -> dict[str, Any]:
    return {
        "algorithm": "sha256",
        "files": {name: sha256_hex(data) for name, data in sorted(files.items())},
        "config": sha256_hex(canonical_json(doc)),
    }


def _read_bytes(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError as exc:
        raise CheckpointError(f"{path}: missing ({what})") from exc
    except OSError as exc:
        raise CheckpointError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from exc


def verified_bytes(directory: str | os.PathLike, name: str, doc: Mapping[str, Any] | None = None) -> bytes:
    """The bytes of file ``name`` of a checkpoint directory, checked against the sha256 its
    ``config.json`` lists (read once: what is checked is what is then decoded).

    Raises:
        CheckpointError: the file is missing, unlisted, or its digest differs.
    """
    d = Path(directory)
    doc = read_config(d) if doc is None else doc
    expected = doc[INTEGRITY_KEY]["files"].get(name)
    path = d / name
    if expected is None:
        raise CheckpointError(
            f"{path}: not listed in {d / CONFIG_FILE} {INTEGRITY_KEY}.files; {STAMP_HINT.format(dir=d)}"
        )
    data = _read_bytes(path, f"listed in {CONFIG_FILE}")
    actual = sha256_hex(data)
    if actual != expected:
        raise CheckpointError(
            f"{path}: sha256 mismatch ({actual[:16]}..., {CONFIG_FILE} lists {expected[:16]}...): "
            f"the file is corrupt, truncated or was modified ({len(data)} bytes)"
        )
    return data


# ----------------------------------------------------------------------------------- config
def config_document(pipeline_config: Mapping[str, Any], train_config: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``config.json`` body of a checkpoint or model directory (without ``integrity``, which
    :func:`save_model` adds)."""
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "pipeline": dict(pipeline_config)}
    if train_config is not None:
        doc["train"] = dict(train_config)
    return doc


def _parse_config(p: Path) -> dict[str, Any]:
    text = _read_bytes(p, "the checkpoint's config")
    try:
        doc = json.loads(text)
    except (UnicodeDecodeError, ValueError) as exc:
        raise CheckpointError(f"{p}: unreadable JSON ({exc})") from exc
    if not isinstance(doc, dict):
        raise CheckpointError(f"{p}: expected a JSON object, got {type(doc).__name__}")
    if doc.get("format") != FORMAT or doc.get("version") != VERSION or "pipeline" not in doc:
        raise CheckpointError(
            f"{p}: not a {FORMAT} v{VERSION} config (format={doc.get('format')!r}, version={doc.get('version')!r})"
        )
    return doc


def read_config(directory: str | os.PathLike, *, verify: bool = True) -> dict[str, Any]:
    """The ``config.json`` of a model/checkpoint directory, checked for format and version and
    (``verify=True``) for its own digest ``integrity.config``.

    Raises:
        CheckpointError: missing, unreadable, another format or version, no ``integrity`` block,
            or a config digest mismatch (the config was edited after it was stamped).
    """
    d = Path(directory)
    p = d / CONFIG_FILE
    doc = _parse_config(p)
    if not verify:
        return doc
    integ = doc.get(INTEGRITY_KEY)
    if (
        not isinstance(integ, dict)
        or integ.get("algorithm") != "sha256"
        or not isinstance(integ.get("files"), dict)
        or not isinstance(integ.get("config"), str)
    ):
        raise CheckpointError(
            f"{p}: carries no {INTEGRITY_KEY} digests (written by an older graspkit, or by hand), so its weights "
            f"cannot be verified; {STAMP_HINT.format(dir=d)}"
        )
    actual = sha256_hex(canonical_json(doc))
    if actual != integ["config"]:
        raise CheckpointError(
            f"{p}: config sha256 mismatch ({actual[:16]}..., {INTEGRITY_KEY}.config lists {integ['config'][:16]}...): "
            "the config was modified after it was written"
        )
    return doc


# ----------------------------------------------------------------------------------- writing
def save_weights(path: str | os.PathLike, module: Any, metadata: Mapping[str, str] | None = None) -> Path:
    """``module.state_dict()`` as one safetensors file (atomic), tensors copied to the CPU."""
    return atomic_write_bytes(path, _weights_bytes(module, metadata))


def _weights_bytes(module: Any, metadata: Mapping[str, str] | None = None) -> bytes:
    from safetensors.torch import save

    # clone: safetensors refuses tensors that share storage; the copy also detaches from the device
    tensors = {k: v.detach().to("cpu", copy=True).contiguous() for k, v in module.state_dict().items()}
    return save(tensors, metadata={"format": "pt", **dict(metadata or {})})


def save_model(
    directory: str | os.PathLike,
    pipeline: Any,
    config: Mapping[str, Any],
    *,
    extra_files: Mapping[str, bytes] | None = None,
) -> Path:
    """Write ``weights.safetensors`` (and ``extra_files``), then ``config.json`` — ``config`` (a
    :func:`config_document`) with the ``integrity`` digests of them all — each atomically.

    ``config.json`` is written last, so a directory whose config exists has every file it lists.
    """
    d = Path(directory)
    files = {WEIGHTS_FILE: _weights_bytes(pipeline), **dict(extra_files or {})}
    for name, data in files.items():
        atomic_write_bytes(d / name, data)
    doc = {k: v for k, v in dict(config).items() if k != INTEGRITY_KEY}
    doc[INTEGRITY_KEY] = _integrity(doc, files)
    atomic_write_json(d / CONFIG_FILE, doc, allow_nan=False)
    return d


def stamp_checkpoint(directory: str | os.PathLike) -> dict[str, str]:
    """Add (or refresh) the ``integrity`` digests of a model/checkpoint directory in place.

    Hashes ``weights.safetensors`` and, when present, ``state.pt`` as they are now and the config
    document without its ``integrity`` key, and rewrites ``config.json`` atomically. Use it only on
    a directory you trust: whatever is there becomes the reference. The weights are parsed first
    (a truncated or non-safetensors file is refused).

    Returns:
        ``{file name: sha256}`` of the files stamped (``"config.json"`` for the config digest).

    Raises:
        CheckpointError: no such directory, an unreadable config or weights file.
    """
    d = Path(directory)
    if not d.is_dir():
        raise CheckpointError(f"{d}: no such checkpoint directory")
    if not (d / WEIGHTS_FILE).is_file():
        raise CheckpointError(f"{d}: no {WEIGHTS_FILE} here (stamp the model or checkpoint directory itself)")
    doc = read_config(d, verify=False)
    files = {WEIGHTS_FILE: _read_bytes(d / WEIGHTS_FILE, "the checkpoint's weights")}
    _decode_weights(files[WEIGHTS_FILE], d / WEIGHTS_FILE, "cpu")
    if (d / STATE_FILE).is_file():
        files[STATE_FILE] = _read_bytes(d / STATE_FILE, "training state")
    body = {k: v for k, v in doc.items() if k != INTEGRITY_KEY}
    body[INTEGRITY_KEY] = _integrity(body, files)
    atomic_write_json(d / CONFIG_FILE, body, allow_nan=False)
    return {**body[INTEGRITY_KEY]["files"], CONFIG_FILE: body[INTEGRITY_KEY]["config"]}


def verify_checkpoint(directory: str | os.PathLike) -> dict[str, str]:
    """Check every digest of a model/checkpoint directory (config and every listed file) and that
    the weights parse; nothing is built. A run or ``checkpoints`` directory is resolved as
    :func:`load_pipeline` does (:func:`resolve_model_dir`).

    Returns:
        ``{file name: sha256}`` of the verified files.

    Raises:
        CheckpointError: naming the first file that fails.
    """
    d = resolve_model_dir(directory)
    doc = read_config(d)
    if WEIGHTS_FILE not in doc[INTEGRITY_KEY]["files"]:
        raise CheckpointError(f"{d / CONFIG_FILE}: {INTEGRITY_KEY}.files does not list {WEIGHTS_FILE}")
    for name in doc[INTEGRITY_KEY]["files"]:
        data = verified_bytes(d, name, doc)
        if name == WEIGHTS_FILE:
            _decode_weights(data, d / name, "cpu")
    return {**doc[INTEGRITY_KEY]["files"], CONFIG_FILE: doc[INTEGRITY_KEY]["config"]}


# ----------------------------------------------------------------------------------- loading
def _decode_weights(data: bytes, where: Path, device: Any) -> dict[str, Any]:
    from safetensors.torch import load

    try:
        tensors = load(data)
    except Exception as exc:  # SafetensorError, or a header that is not JSON
        raise CheckpointError(f"{where}: not a readable safetensors file ({type(exc).__name__}: {exc})") from exc
    return {k: v.to(device) for k, v in tensors.items()} if str(device) != "cpu" else tensors


def load_weights(path: str | os.PathLike, device: Any = "cpu", *, sha256: str | None = "config") -> dict[str, Any]:
    """The tensors of a safetensors file, checked before they are decoded.

    Args:
        path: the weights file.
        device: where the tensors go.
        sha256: ``"config"`` (default): the digest the ``config.json`` beside the file lists (that
            config verified too); a 64-hex digest: that one; ``None``: no check (only for files you
            produced yourself in this process).

    Raises:
        CheckpointError: missing, unlisted, digest mismatch, or not a safetensors file.
    """
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such weights file")
    if sha256 == "config":
        data = verified_bytes(p.parent, p.name)
    else:
        data = _read_bytes(p, "weights")
        if sha256 is not None and sha256_hex(data) != sha256:
            raise CheckpointError(f"{p}: sha256 mismatch ({sha256_hex(data)[:16]}..., expected {sha256[:16]}...)")
    return _decode_weights(data, p, device)


def load_state_dict_strict(module: Any, state: Mapping[str, Any], where: str) -> None:
    """``module.load_state_dict(state, strict=True)`` with a :class:`CheckpointError` listing the mismatch."""
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{where}: weights do not fit the pipeline built from its config: {exc}") from exc


def latest_checkpoint(root: str | os.PathLike) -> Path | None:
    """The checkpoint directory ``<root>/latest.json`` names, or None when there is no ``latest.json``.

    Raises:
        CheckpointError: an unreadable ``latest.json``, or one naming an incomplete directory.
    """
    p = Path(root) / LATEST_FILE
    if not p.is_file():
        return None
    try:
        name = json.loads(p.read_text())["name"]
        if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
            raise ValueError(f"bad checkpoint name {name!r}")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{p}: unreadable ({exc})") from exc
    d = Path(root) / name
    missing = [f for f in (WEIGHTS_FILE, CONFIG_FILE, STATE_FILE) if not (d / f).is_file()]
    if missing:
        raise CheckpointError(f"{p} names {d}, which lacks {missing}")
    return d


def resolve_model_dir(path: str | os.PathLike) -> Path:
    """A run directory, a ``checkpoints`` directory or a model/checkpoint directory -> the
    directory holding the weights to load (a run's ``model/``, else its newest checkpoint).

    Raises:
        CheckpointError: nothing loadable there.
    """
    path = Path(path)
    if not path.is_dir():
        raise CheckpointError(f"{path}: no such checkpoint directory")
    if (path / WEIGHTS_FILE).is_file():
        return path
    if (path / MODEL_DIR / WEIGHTS_FILE).is_file():
        return path / MODEL_DIR
    for ckpts in (path, path / CHECKPOINT_DIR):
        latest = latest_checkpoint(ckpts)
        if latest is not None:
            return latest
    raise CheckpointError(
        f"{path}: no {WEIGHTS_FILE} here, in {MODEL_DIR}/ or in a checkpoint listed by {CHECKPOINT_DIR}/{LATEST_FILE}"
    )


def export_half(source: str | os.PathLike, destination: str | os.PathLike) -> Path:
    """Copy a saved pipeline with its floating-point weights cast to float16 (half the size; loaded
    back into float32 modules), digests verified on the way in and stamped on the way out.

    Args:
        source: a run, model or checkpoint directory (:func:`resolve_model_dir`).
        destination: the model directory to write (``config.json`` + ``weights.safetensors``).
    Returns:
        ``destination``.
    """
    import torch

    directory = resolve_model_dir(source)
    doc = read_config(directory)
    weights = _decode_weights(verified_bytes(directory, WEIGHTS_FILE, doc), directory / WEIGHTS_FILE, "cpu")
    half = {k: v.to(torch.float16) if v.is_floating_point() else v for k, v in weights.items()}
    from safetensors.torch import save

    data = save({k: v.contiguous() for k, v in half.items()}, metadata={"format": "pt"})
    dest = Path(destination)
    atomic_write_bytes(dest / WEIGHTS_FILE, data)
    body = {k: v for k, v in doc.items() if k != INTEGRITY_KEY}
    body[INTEGRITY_KEY] = _integrity(body, {WEIGHTS_FILE: data})
    atomic_write_json(dest / CONFIG_FILE, body, allow_nan=False)
    from graspkit.pipeline.ranking import RANKER_DIR, load_ranker, save_ranker

    if (directory / RANKER_DIR / "ranker.json").is_file():  # the ranker goes along (float64, a few kB)
        info = json.loads((directory / RANKER_DIR / "ranker.json").read_text()).get("info", {})
        save_ranker(load_ranker(directory / RANKER_DIR), dest / RANKER_DIR, info)
    return dest


INIT_SLOTS: tuple[str, ...] = ("detector", "normal_source", "head")
"""Pipeline slots whose weights :func:`load_component_weights` can take from another checkpoint."""


def _without_options(slot_config: Any, names: tuple[str, ...]) -> Any:
    """A slot config ``{"name", "options"}`` without the options ``names`` (as is otherwise)."""
    if not isinstance(slot_config, Mapping) or not isinstance(slot_config.get("options"), Mapping):
        return slot_config
    return {**slot_config, "options": {k: v for k, v in slot_config["options"].items() if k not in names}}


def load_component_weights(
    pipeline: Any, slot: str, checkpoint_dir: str | os.PathLike, expected: Mapping[str, Any] | None = None
) -> Path:
    """Load one component's weights (``slot`` in :data:`INIT_SLOTS`) from a saved pipeline into
    ``pipeline`` (e.g. a detector trained once, shared by two pipelines that differ elsewhere).

    The saved pipeline must have built that slot from the same registered component with the same
    options (``expected``: this pipeline's slot config as saved, ``{"name": ..., "options": ...}``;
    compared with the saved config's when given), and every weight must fit (strict). Options the
    component declares in ``loss_options`` (those that shape only its training loss, e.g. the dense
    head's ``near_radius``) may differ: fine-tuning with another loss starts from the same weights.
    Options it declares in ``branch_options`` (those that add or remove an auxiliary branch, e.g.
    the heatmap detector's objectness branch) may differ too: every weight outside the branches'
    modules (``branch_prefixes``) must still fit exactly; a branch this pipeline has and the saved
    one lacks keeps its fresh initialisation (unless the component's ``adapt_state_dict`` supplies
    it, as the dense head seeds a contact map from its dense depth branch), and a saved branch this
    pipeline lacks is not loaded.
    Options in ``inference_options`` (decoding only, e.g. the detector's ``nms_kernel``, a normal
    source's ``closing_direction``) may differ. The head's arguments the pipeline supplies itself
    (``PIPELINE_HEAD_ARGS``: ``fields``, ``in_chans``, ...) are not part of the comparison: a saved
    config may list their factory defaults, never the values the pipeline built with.

    A component may adapt the saved weights before the strict load by defining
    ``adapt_state_dict(state, saved_slot_config, saved_pipeline_config) -> state`` (``state``: the
    slot's saved weights, keys without the slot prefix; the configs as saved); a
    :class:`~graspkit.core.errors.ConfigError` it raises (a case it refuses) becomes a
    :class:`CheckpointConfigError`. The dense head uses it to initialise a head with normal input
    channels from one trained without normals
    (:meth:`~graspkit.components.dense.DenseFieldHead.adapt_state_dict`).

    Returns:
        the model directory the weights came from.
    Raises:
        CheckpointError: nothing loadable, digests, or weights that do not fit;
        CheckpointConfigError: an unknown slot, or the saved slot differs from this pipeline's.
    """
    if slot not in INIT_SLOTS:
        raise CheckpointConfigError(f"init: {slot!r} is not one of {list(INIT_SLOTS)}")
    directory = resolve_model_dir(checkpoint_dir)
    doc = read_config(directory)
    saved_pipeline = doc.get("pipeline") or {}
    saved = saved_pipeline.get(slot)
    mine = None if expected is None else dict(expected)
    component = getattr(pipeline, slot, None)
    kinds = ("loss_options", "branch_options", "inference_options")
    loss_only = tuple(name for kind in kinds for name in getattr(component, kind, ()))
    if slot == "head":  # supplied by the pipeline (fields, in_chans, ...), not the head's own options
        from graspkit.pipeline.pipeline import PIPELINE_HEAD_ARGS

        loss_only += PIPELINE_HEAD_ARGS
    if mine is not None and _without_options(saved, loss_only) != _without_options(mine, loss_only):
        raise CheckpointConfigError(
            f"init.{slot}={checkpoint_dir}: its {slot} is {saved}, this pipeline's is {mine}; weights of another "
            "component or other options do not transfer"
        )
    weights = _decode_weights(verified_bytes(directory, WEIGHTS_FILE, doc), directory / WEIGHTS_FILE, "cpu")
    prefix = f"{slot}."
    state = {k[len(prefix) :]: v for k, v in weights.items() if k.startswith(prefix)}
    module = getattr(pipeline, slot)
    adapt = getattr(module, "adapt_state_dict", None)
    if callable(adapt):
        try:
            state = dict(adapt(state, saved, saved_pipeline))
        except ConfigError as exc:
            raise CheckpointConfigError(f"init.{slot}={checkpoint_dir}: {exc}") from exc
    own = module.state_dict()
    device = next((t.device for t in own.values()), "cpu")
    prefixes = tuple(getattr(module, "branch_prefixes", ()))
    if prefixes:  # a branch present on one side only: keep this module's initialisation / drop the saved one
        state = {k: v for k, v in state.items() if k in own or not k.startswith(prefixes)}
        state |= {k: v for k, v in own.items() if k.startswith(prefixes) and k not in state}
    load_state_dict_strict(module, {k: v.to(device) for k, v in state.items()}, f"{directory / WEIGHTS_FILE} [{slot}]")
    return directory


def load_pipeline(checkpoint_dir: str | os.PathLike, *, device: Any = "cpu") -> Any:
    """Rebuild a :class:`~graspkit.pipeline.GraspPipeline` from a saved config and load its weights.

    The config's own digest and the weights' sha256 are checked before anything is built.

    Args:
        checkpoint_dir: a model directory (``<run>/model``), a checkpoint directory, a run's output
            directory (its ``model/``, else its newest checkpoint) or a ``checkpoints`` directory.
        device: where the weights go.
    Returns:
        the pipeline in eval mode, every weight loaded (strict: missing or unexpected keys raise);
        with the directory's ``ranker/`` (:mod:`graspkit.pipeline.ranking`) as its ``ranker``.
    Raises:
        CheckpointError: nothing loadable there, a bad or unstamped ``config.json``, a digest
            mismatch, unreadable weights, or weights that do not fit.
        CheckpointConfigError: the saved config names components that are not registered now.
    """
    from graspkit.pipeline.pipeline import GraspPipeline, PipelineConfig

    directory = resolve_model_dir(checkpoint_dir)
    doc = read_config(directory)
    weights = _decode_weights(verified_bytes(directory, WEIGHTS_FILE, doc), directory / WEIGHTS_FILE, "cpu")
    try:
        cfg = PipelineConfig.model_validate(doc["pipeline"])
        pipeline = GraspPipeline.from_config(cfg)
    except (GraspkitError, ValueError, TypeError) as exc:  # pydantic ValidationError, registry errors
        errors = getattr(exc, "errors", None)
        text = "; ".join(e["msg"] for e in errors()) if callable(errors) else " ".join(str(exc).split())
        raise CheckpointConfigError(
            f"{directory / CONFIG_FILE}: the saved pipeline config is not valid now: {text}"
        ) from exc
    load_state_dict_strict(pipeline, weights, str(directory / WEIGHTS_FILE))
    from graspkit.pipeline.ranking import RANKER_DIR, load_ranker

    if (directory / RANKER_DIR / "ranker.json").is_file():  # a learned ranking of the decoded grasps
        pipeline.ranker = load_ranker(directory / RANKER_DIR)
    return pipeline.to(device).eval()
