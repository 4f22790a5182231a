"""Checkpoint directories: weights in an open format and ``pickeval-model.json``, checked on load.

``pickeval-model.json`` holds the model's kind, its config (TOML text from `dumps_toml`, read back by
`loads_config`), feature set and crop set versions, the split it was trained on, the training-data
fingerprint (the manifest's committed source ids), validation metrics, the pickeval version, the
sha256 of every weight file and a content hash over all of that. Beside the weights,
``training-picks.parquet`` lists the picks the model was fitted and early-stopped on
(`pickeval.models.training_picks`); it is hashed like a weight file, so it cannot be changed either.
Loading reads JSON and the weight format's own parser; nothing is unpickled and no code runs. A
changed weight file or a changed field makes the hashes disagree, and the checkpoint is refused.

Every weight file a kind reads must be listed and hashed (a loader names them: ``weights=``), and every
listed file must lie in the folder: a symbolic link that leaves it is refused before a byte is read,
and no message quotes a file's content. The hashes are plain sha256 anyone can recompute: they detect
accidents (a damaged copy, a file changed by hand, weights swapped between folders), not attackers,
who can rewrite a file and its hashes together; pickeval signs nothing. What a hostile checkpoint
can still do is bounded by the checks of each format's loader (`pickeval.models.xgb_json`,
`pickeval.models.safetensors_header`) and, in re-evaluation, by loading it in a child process.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pickeval._version import __version__
from pickeval.errors import ConfigError, ModelError
from pickeval.models.training_picks import TrainingPicks, read_training_picks, write_training_picks

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = [
    "CHECKPOINT_FORMAT_VERSION",
    "METADATA_FILE",
    "CheckpointMeta",
    "ModelNotFoundError",
    "OutputExistsError",
    "check_new_checkpoint_folder",
    "read_checkpoint",
    "read_checkpoint_training_picks",
    "write_checkpoint",
]


class ModelNotFoundError(ModelError, ConfigError):
    """The model named is neither a built-in nor a checkpoint folder: fix the name or the path (exit 2)."""


class OutputExistsError(ModelError, ConfigError):
    """The folder given for a new checkpoint (``--out``) is not empty: pickeval never writes over
    earlier results (exit 2)."""


def check_new_checkpoint_folder(out: Path | str) -> Path:
    """``out`` as the folder of a new checkpoint, checked before any training starts: refused when it
    is not empty (`OutputExistsError`) or cannot be made (`ModelError`), so no work is lost to it.
    Nothing is created here: a run that fails leaves no folder behind."""
    folder = Path(out)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        msg = f"{folder}: not empty; pass a new folder for the checkpoint (--out)"
        raise OutputExistsError(msg)
    parent = folder
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:  # a real probe: permission bits say nothing for root or on read-only and virtual file systems
        tempfile.TemporaryDirectory(dir=parent, prefix=".pickeval-probe-").cleanup()
    except OSError as err:
        msg = f"{folder}: cannot be created in {parent} ({err.strerror or err}); pass a writable --out"
        raise ModelError(msg) from err
    return folder


METADATA_FILE = "pickeval-model.json"
CHECKPOINT_FORMAT_VERSION = 1
"""Bumped whenever pickeval-model.json changes incompatibly."""
MAX_METADATA_BYTES = 64 << 20
"""pickeval-model.json is text of a few kB (a deep model's tensor shapes: some 100 kB); larger is not
one written by pickeval, and is refused before it is read."""


@dataclass(frozen=True)
class CheckpointMeta:
    kind: str
    name: str
    config_toml: str
    feature_set_version: int | None
    crop_set_version: int | None
    split: str
    training_sources: tuple[str, ...]
    validation: dict[str, float]
    files: dict[str, str] = field(default_factory=dict)  # weight file -> sha256
    extra: dict[str, Any] = field(default_factory=dict)  # kind-specific facts (best iteration, ...)
    pickeval_version: str = __version__
    content_hash: str = ""
    # Facts about the run that trained it (seconds, throughput, device): stored, but not part of the
    # content hash, so the same model trained twice keeps its id (and its stored evaluations).
    run: dict[str, Any] = field(default_factory=dict)

    @property
    def training_fingerprint(self) -> str:
        return hashlib.sha256("\n".join(sorted(self.training_sources)).encode()).hexdigest()

    def body(self) -> dict[str, Any]:
        """Every field but the content hash, as stored."""
        return {
            "format_version": CHECKPOINT_FORMAT_VERSION,
            "kind": self.kind,
            "name": self.name,
            "config": self.config_toml,
            "feature_set_version": self.feature_set_version,
            "crop_set_version": self.crop_set_version,
            "split": self.split,
            "training_data": {
                "fingerprint": self.training_fingerprint,
                "sources": sorted(self.training_sources),
            },
            "validation": self.validation,
            "files": dict(sorted(self.files.items())),
            "extra": self.extra,
            "pickeval_version": self.pickeval_version,
        }

    def computed_hash(self) -> str:
        canonical = json.dumps(self.body(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(canonical.encode()).hexdigest()


def file_sha256(path: Path) -> str:
    """The sha256 of a file, read in 1 MiB pieces (weight files may be large)."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while chunk := handle.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def write_checkpoint(
    out: Path,
    meta: CheckpointMeta,
    weight_files: list[str],
    *,
    training_picks: TrainingPicks | None = None,
) -> CheckpointMeta:
    """Hash the weight files already written in ``out`` (and ``training_picks``, written here) and
    write ``pickeval-model.json`` last, so a directory without it is an unfinished checkpoint.
    Returns the metadata with its hashes."""
    names = list(weight_files)
    if training_picks is not None:
        names.append(write_training_picks(out, training_picks))
    files = {name: file_sha256(out / name) for name in names}
    stamped = CheckpointMeta(**{**meta.__dict__, "files": files, "content_hash": ""})
    try:
        final = CheckpointMeta(**{**stamped.__dict__, "content_hash": stamped.computed_hash()})
        stored = {**final.body(), "run": final.run, "content_hash": final.content_hash}
        text = json.dumps(stored, indent=2, allow_nan=False)
    except ValueError as err:  # NaN or infinity among the metrics: JSON has no such numbers
        msg = f"{out / METADATA_FILE}: a field holds NaN or infinity ({err}); not written"
        raise ModelError(msg) from err
    tmp = out / f".{METADATA_FILE}.tmp"
    try:
        tmp.write_text(text + "\n")
        tmp.replace(out / METADATA_FILE)
    except OSError as err:
        msg = f"{out / METADATA_FILE}: cannot be written ({err.strerror or err})"
        raise ModelError(msg) from err
    return final


def _damaged(where: Path, why: str) -> ModelError:
    return ModelError(f"{where}: {why}; the checkpoint is damaged, retrain it")


def _field(data: dict[str, Any], name: str, kind: type | tuple[type, ...], where: Path) -> Any:
    value = data.get(name)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise _damaged(where, f"field {name!r} is missing or not a {kind}")
    return value


def _version(data: dict[str, Any], name: str, where: Path) -> int | None:
    value = data.get(name)
    if value is not None and (not isinstance(value, int) or isinstance(value, bool)):
        raise _damaged(where, f"field {name!r} is not a version number")
    return value


def _strings(values: list[Any], name: str, where: Path) -> tuple[str, ...]:
    if not all(isinstance(v, str) for v in values):
        raise _damaged(where, f"field {name!r} holds entries that are not strings")
    return tuple(values)


def _metrics(values: dict[str, Any], where: Path) -> dict[str, float]:
    bad = [
        str(k)
        for k, v in values.items()
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v)
    ]
    if bad:
        raise _damaged(where, f"field 'validation' has entries that are not finite numbers ({bad[0]!r})")
    return dict(values)  # as stored: the content hash covers them


def _hashes(values: dict[str, Any], where: Path) -> dict[str, str]:
    if not all(isinstance(v, str) and len(v) == 64 for v in values.values()):
        raise _damaged(where, "field 'files' holds an entry that is not a sha256")
    return dict(values)


class _NotJsonNumber(ModelError):
    """NaN or Infinity in the metadata (Python's JSON extension); becomes the `ModelError` naming it."""


def _no_constant(name: str) -> Any:
    msg = f"{name} is not a JSON number"
    raise _NotJsonNumber(msg)


def _inside(folder: Path, path: Path) -> bool:
    """Whether ``path``, its symbolic links followed, lies in ``folder`` (itself possibly a link)."""
    return path.resolve().parent == folder.resolve()


def _load_metadata(folder: Path) -> dict[str, Any]:
    meta_path = folder / METADATA_FILE
    if not meta_path.is_file():
        msg = f"{folder}: no {METADATA_FILE}; pass a checkpoint folder written by `pickeval train`"
        raise ModelNotFoundError(msg)
    if not _inside(folder, meta_path):
        msg = f"{meta_path}: a symbolic link out of the checkpoint folder; refused (copy the file in)"
        raise ModelError(msg)
    try:
        if meta_path.stat().st_size > MAX_METADATA_BYTES:
            raise _damaged(meta_path, f"larger than {MAX_METADATA_BYTES >> 20} MiB")
        data = json.loads(meta_path.read_bytes(), parse_constant=_no_constant)
    except (OSError, ValueError, _NotJsonNumber) as err:  # JSONDecodeError is a ValueError
        raise _damaged(meta_path, f"cannot be read as JSON ({err})") from err
    except RecursionError as err:  # arrays nested thousands deep
        raise _damaged(meta_path, "cannot be read as JSON (nested too deep)") from err
    if not isinstance(data, dict):
        raise _damaged(meta_path, "not a JSON object")
    return data


def read_checkpoint(path: Path | str, *, weights: Sequence[str] = ()) -> CheckpointMeta:
    """The checked metadata of checkpoint directory ``path``: format version, the type of every
    field, every weight file's sha256 and the content hash. ``weights`` are the files the caller's
    kind reads: each must be listed (so hashed). `ModelError` naming the file and the fix otherwise."""
    folder = Path(path)
    meta_path = folder / METADATA_FILE
    data = _load_metadata(folder)
    version = data.get("format_version")
    if version != CHECKPOINT_FORMAT_VERSION:
        msg = (
            f"{meta_path}: checkpoint format_version {version!r}, this pickeval reads "
            f"{CHECKPOINT_FORMAT_VERSION}; retrain the model with this pickeval (`pickeval train ...`) "
            "or load it with the pickeval release that wrote it"
        )
        raise ModelError(msg)
    training = _field(data, "training_data", dict, meta_path)
    meta = CheckpointMeta(
        kind=_field(data, "kind", str, meta_path),
        name=_field(data, "name", str, meta_path),
        config_toml=_field(data, "config", str, meta_path),
        feature_set_version=_version(data, "feature_set_version", meta_path),
        crop_set_version=_version(data, "crop_set_version", meta_path),
        split=_field(data, "split", str, meta_path),
        training_sources=_strings(_field(training, "sources", list, meta_path), "sources", meta_path),
        validation=_metrics(_field(data, "validation", dict, meta_path), meta_path),
        files=_hashes(_field(data, "files", dict, meta_path), meta_path),
        extra=_field(data, "extra", dict, meta_path),
        pickeval_version=_field(data, "pickeval_version", str, meta_path),
        content_hash=_field(data, "content_hash", str, meta_path),
        run=run if isinstance(run := data.get("run"), dict) else {},
    )
    unlisted = [name for name in weights if name not in meta.files]
    if unlisted:
        msg = (
            f"{meta_path}: the {meta.kind} weights {', '.join(unlisted)} are not listed in its 'files', "
            "so nothing checks them. Refusing the checkpoint: retrain it or restore the original file"
        )
        raise ModelError(msg)
    for name, expected in meta.files.items():
        weight = folder / name
        if Path(name).name != name or name in {"", ".", ".."} or not weight.is_file():
            msg = f"{weight}: weight file missing; the checkpoint is incomplete, retrain it"
            raise ModelError(msg)
        if not _inside(folder, weight):
            msg = (
                f"{weight}: a symbolic link out of the checkpoint folder; refused, never read "
                "(copy the file into the folder)"
            )
            raise ModelError(msg)
        if file_sha256(weight) != expected:
            msg = (
                f"{weight}: its sha256 differs from the one in {METADATA_FILE}; the weights were changed "
                "after training. Refusing the checkpoint: retrain it or restore the original files"
            )
            raise ModelError(msg)
    if meta.computed_hash() != meta.content_hash:
        msg = (
            f"{meta_path}: content hash mismatch, a field was changed after training. Refusing the "
            "checkpoint: retrain it or restore the original file"
        )
        raise ModelError(msg)
    return meta


def read_checkpoint_training_picks(path: Path | str) -> TrainingPicks:
    """The checked training picks of checkpoint directory ``path`` (unknown when it recorded none)."""
    return read_training_picks(path, read_checkpoint(path).files)
