"""``manifest.json`` (pydantic :class:`SceneManifest`, ``extra="forbid"``, strict, no NaN/inf) and its
digest sidecar ``manifest.digest.json``: the models, parsing and building a manifest, reading
one checked against its digest, the digest document.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_rotation
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import CodecContext
from graspkit.data.format.encoding import _read_bytes, _sha256
from graspkit.data.format.errors import SceneFormatError
from graspkit.data.format.spec import (
    _SCENE_DIR_RE,
    FORMAT_NAME,
    GRASPS_FILE,
    MANIFEST_DIGEST_FILE,
    MANIFEST_DIGEST_FORMAT,
    MANIFEST_FILE,
    SUPPORTED_VERSIONS,
    Layout,
    StyleSplit,
)
from graspkit.data.objects import MaterialClass, Split


def _rigid(m: tuple) -> tuple:
    T = np.asarray(m, dtype=np.float64)
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"bottom row must be [0, 0, 0, 1], got {T[3].tolist()}")
    check_rotation(T[:3, :3], "rotation")
    return m


def _unit3(v: tuple) -> tuple:
    n = float(np.linalg.norm(np.asarray(v, dtype=np.float64)))
    if abs(n - 1.0) > 1e-6:
        raise ValueError(f"must be a unit vector, got norm {n:.6g}")
    return v


def _relpath(p: str) -> str:
    parts = p.split("/")
    if not p or p.startswith("/") or "\\" in p or any(s in ("", ".", "..") for s in parts):
        raise ValueError(f"must be a relative POSIX path inside the scene folder, got {p!r}")
    if p == MANIFEST_FILE:
        raise ValueError(f"{MANIFEST_FILE} cannot list itself")
    return p


_Row4 = tuple[float, float, float, float]


Matrix4 = Annotated[tuple[_Row4, _Row4, _Row4, _Row4], AfterValidator(_rigid)]
"""A rigid 4x4 transform as a nested list of rows."""


RelPath = Annotated[str, AfterValidator(_relpath)]


Sha256 = Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]


_UnitInterval = Annotated[float, Field(ge=0.0, le=1.0)]


_CONFIG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class StyleInfo(BaseModel):
    """The visual style (table/background/lighting set) of a scene and its split."""

    model_config = _CONFIG
    name: str = Field(min_length=1)
    split: StyleSplit


class ObjectRecord(BaseModel):
    """One object of a scene as the manifest stores it."""

    model_config = _CONFIG
    name: str = Field(min_length=1)
    family: str = Field(min_length=1)
    material: MaterialClass
    split: Split
    mesh: RelPath
    T_world_from_obj: Matrix4
    color: tuple[_UnitInterval, _UnitInterval, _UnitInterval]
    params: dict[str, Any]


class ViewRecord(BaseModel):
    """One camera view of a scene."""

    model_config = _CONFIG
    index: int = Field(ge=0)
    T_world_from_cam: Matrix4
    rgb: RelPath
    geometry: RelPath
    keypoints: RelPath


class GeneratorInfo(BaseModel):
    """What wrote the scene: graspkit's version and the (resolved) generator config."""

    model_config = _CONFIG
    graspkit_version: str = Field(min_length=1)
    config: dict[str, Any]


class SourceInfo(BaseModel):
    """Where an imported scene came from (``graspkit import-bop``): the dataset, split and image."""

    model_config = _CONFIG
    format: Literal["bop"]
    dataset: str = Field(min_length=1)
    split: str = Field(min_length=1)
    scene_id: int = Field(ge=0)
    im_id: int = Field(ge=0)
    details: dict[str, Any] = Field(default_factory=dict)


class BaseFrameInfo(BaseModel):
    """How the world (= base) frame was obtained: ``generator`` (synthetic table, z = 0),
    ``ransac`` (plane fitted to the capture's depth), ``objects`` (plane under the posed meshes)
    or ``dataset_world`` (the dataset's own world frame); ``stats`` of the estimate."""

    model_config = _CONFIG
    method: Literal["generator", "ransac", "objects", "dataset_world"]
    stats: dict[str, Any] = Field(default_factory=dict)


class SceneManifest(BaseModel):
    """``manifest.json`` of format version 2 or 1 (see the module docstring for every field)."""

    model_config = _CONFIG
    format: Literal["graspkit-scene"]
    format_version: Literal[1, 2]
    scene_id: int = Field(ge=0)
    seed: int
    object_split: Split
    style: StyleInfo
    layout: Layout
    intrinsics: CameraIntrinsics
    gripper: ParallelJawGripper
    platform_normal: Annotated[tuple[float, float, float], AfterValidator(_unit3)]
    objects: tuple[ObjectRecord, ...] = Field(min_length=1)
    views: tuple[ViewRecord, ...] = Field(min_length=1)
    render: dict[str, Any]
    generator: GeneratorInfo
    files: dict[RelPath, Sha256]
    source: SourceInfo | None = None
    base_frame: BaseFrameInfo | None = None

    @model_validator(mode="after")
    def _consistent(self) -> SceneManifest:
        for i, v in enumerate(self.views):
            if v.index != i:
                raise ValueError(f"views.{i}.index: must equal its position {i}, got {v.index}")
        if self.layout == "single" and len(self.objects) != 1:
            raise ValueError(f"layout 'single' needs exactly one object, got {len(self.objects)}")
        missing = [p for p in self.referenced_files() if p not in self.files]
        if missing:
            raise ValueError(f"files: no checksum for referenced file(s) {missing}")
        return self

    def referenced_files(self) -> list[str]:
        """Every path the manifest's objects, grasps and views refer to."""
        out = [o.mesh for o in self.objects] + [GRASPS_FILE]
        for v in self.views:
            out += [v.rgb, v.geometry, v.keypoints]
        return out

    def codec_context(self, view: int) -> CodecContext:
        """:class:`CodecContext` (intrinsics, ``T_base_from_cam``, platform normal, gripper) of ``view``."""
        return CodecContext(
            intrinsics=self.intrinsics,
            T_base_from_cam=np.asarray(self.views[view].T_world_from_cam, dtype=np.float64),
            platform_normal=np.asarray(self.platform_normal, dtype=np.float64),
            gripper=self.gripper,
        )


def _format_validation_error(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<root>"
        lines.append(f"{loc}: {e['msg']}")
    return f"{len(lines)} validation error(s): " + "; ".join(lines)


def _parse_manifest(text: str, where: str) -> SceneManifest:
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneFormatError(f"{where}: invalid JSON ({e})") from e
    if not isinstance(raw, dict):
        raise SceneFormatError(f"{where}: expected a JSON object, got {type(raw).__name__}")
    if raw.get("format") != FORMAT_NAME:
        raise SceneFormatError(f"{where}: format: expected {FORMAT_NAME!r}, got {raw.get('format')!r}")
    version = raw.get("format_version")
    if version not in SUPPORTED_VERSIONS or isinstance(version, bool):
        raise SceneFormatError(
            f"{where}: format_version: unknown version {version!r}; this graspkit reads {list(SUPPORTED_VERSIONS)}"
        )
    try:
        return SceneManifest.model_validate_json(text, strict=True)
    except ValidationError as e:
        raise SceneFormatError(f"{where}: {_format_validation_error(e)}") from e


def _read_manifest_digest(scene_dir: Path) -> dict[str, Any] | None:
    """The parsed ``manifest.digest.json`` of a scene folder, or None when there is none."""
    dpath = scene_dir / MANIFEST_DIGEST_FILE
    try:
        doc = json.loads(dpath.read_bytes())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        raise SceneFormatError(f"{dpath}: unreadable ({type(e).__name__}: {e})") from e
    ok = (
        isinstance(doc, dict)
        and doc.get("format") == MANIFEST_DIGEST_FORMAT
        and doc.get("version") == 1
        and isinstance(doc.get("manifest_sha256"), str)
        and isinstance(doc.get("sizes"), dict)
        and all(isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) for k, v in doc["sizes"].items())
    )
    if not ok:
        raise SceneFormatError(f"{dpath}: not a {MANIFEST_DIGEST_FORMAT} v1 document")
    return doc


def _read_manifest_verified(scene_dir: Path) -> tuple[SceneManifest, dict[str, Any] | None]:
    """The manifest, checked against ``manifest.digest.json`` when the scene has one; and that digest."""
    mpath = scene_dir / MANIFEST_FILE
    raw = _read_bytes(mpath, "not a complete scene folder")
    digest = _read_manifest_digest(scene_dir)
    if digest is not None:
        actual = _sha256(raw)
        if actual != digest["manifest_sha256"]:
            raise SceneFormatError(
                f"{mpath}: checksum mismatch (sha256 {actual[:16]}..., {MANIFEST_DIGEST_FILE} lists "
                f"{digest['manifest_sha256'][:16]}...); the manifest is corrupt or was modified"
            )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SceneFormatError(f"{mpath}: unreadable ({type(e).__name__}: {e})") from e
    manifest = _parse_manifest(text, str(mpath))
    m = _SCENE_DIR_RE.match(scene_dir.name)
    if m is not None and int(m.group(1)) != manifest.scene_id:
        raise SceneFormatError(
            f"{mpath}: scene_id: {manifest.scene_id} does not match the folder name {scene_dir.name!r}"
        )
    if digest is not None:
        unsized = sorted(set(manifest.files) - set(digest["sizes"]))
        if unsized:
            raise SceneFormatError(f"{scene_dir / MANIFEST_DIGEST_FILE}: sizes: lacks {unsized[:3]}")
    return manifest, digest


def _read_manifest(scene_dir: Path) -> SceneManifest:
    manifest, _ = _read_manifest_verified(scene_dir)
    return manifest


def _digest_document(scene_dir: Path, files: Sequence[str]) -> dict[str, Any]:
    raw = (scene_dir / MANIFEST_FILE).read_bytes()
    sizes = {rel: (scene_dir / rel).stat().st_size for rel in [MANIFEST_FILE, *files]}
    return {"format": MANIFEST_DIGEST_FORMAT, "version": 1, "manifest_sha256": _sha256(raw), "sizes": sizes}


def _build_manifest(d: dict[str, Any], where: str) -> SceneManifest:
    try:
        # through JSON: what is validated is exactly what will be read back (strict, no NaN)
        return SceneManifest.model_validate_json(json.dumps(d), strict=True)
    except (TypeError, ValueError) as e:
        if isinstance(e, ValidationError):
            raise SceneFormatError(f"{where}: manifest: {_format_validation_error(e)}") from e
        raise SceneFormatError(f"{where}: manifest is not JSON-serialisable ({e})") from e
