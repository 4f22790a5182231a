"""Every error pickeval raises on purpose: one base, one family per layer.

A caller catches `PickevalError` for "pickeval refused or failed, with a message meant for a person";
anything else escaping pickeval is a bug. The families say who has to act:

- `ConfigError`: a setting is wrong (a config file, a topic map, a command-line option). Fix the input.
- `LogReadError`: a log cannot be read (not a log, damaged beyond recovery, unknown format).
- `LakeError`: the lake cannot be used as asked (damaged part file, missing lake, disk full);
  `LakeLockedError` when another run holds it; `FormatVersionError` when it was written by another
  format version.
- `DecodeError`: a message of the log contract holds values pickeval cannot turn into rows.
- `EngineError`: the executor cannot run (an unknown engine, Ray missing).
- `SimError`: the synthetic cell cannot write its logs.
- `ModelError`: a model or checkpoint cannot be used (tampered, another format or feature set).

Layers name their own members of a family beside the code that raises them (`pickeval.metrics.errors.
MetricError`, a `ValueError` too, the face scikit-learn's metrics show; `pickeval.reports.errors.
ReportError`). A refusal that is the caller's to fix (a wrong option, a model name that is not there,
an output folder that is not empty) is a `ConfigError` as well as a member of its layer's family, so
that it exits 2.

The CLI maps the families to exit codes in one place (`EXIT_CODES`).
"""

from __future__ import annotations

__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_LOCKED",
    "EXIT_OK",
    "EXIT_USAGE",
    "ConfigError",
    "DecodeError",
    "EngineError",
    "FormatVersionError",
    "LakeError",
    "LakeLockedError",
    "LogReadError",
    "ModelError",
    "PickevalError",
    "SimError",
    "exit_code",
]

EXIT_OK = 0
EXIT_FAILED = 1
"""The work failed: nothing could be read, a lake file is damaged, a model cannot be loaded."""
EXIT_USAGE = 2
"""Bad usage or configuration: fix the command line or the config file and run again."""
EXIT_LOCKED = 3
"""Another pickeval run holds the lake: wait for it (or for a killed one's lock to be released)."""
EXIT_INTERRUPTED = 130
"""Interrupted (Ctrl-C); whatever was committed before stays committed."""


class PickevalError(Exception):
    """Base of every error pickeval raises on purpose; the message is meant for a person."""


class ConfigError(PickevalError, ValueError):
    """A setting is wrong: the message names the file (or option), the field and the allowed values."""


class LogReadError(PickevalError):
    """A log cannot be read; the message names the file and why."""


class LakeError(PickevalError):
    """The lake cannot be used as asked; the message names the file and the fix."""


class LakeLockedError(LakeError):
    """Another run (ingest, features, predict) holds the lake's lock."""


class FormatVersionError(LakeError):
    """A file was written with another on-disk format version than this pickeval reads."""


class DecodeError(PickevalError, ValueError):
    """A message's values cannot be turned into lake rows (wrong encoding, size, or range)."""


class EngineError(PickevalError):
    """The executor cannot run as configured (unknown engine, Ray not installed)."""


class SimError(PickevalError):
    """The synthetic cell cannot write its logs."""


class ModelError(PickevalError):
    """A model cannot be trained, loaded or applied; the message names the checkpoint and the fix."""


_EXIT_CODES: tuple[tuple[type[PickevalError], int], ...] = (
    (LakeLockedError, EXIT_LOCKED),
    (ConfigError, EXIT_USAGE),
    (EngineError, EXIT_USAGE),
    (PickevalError, EXIT_FAILED),
)


def exit_code(error: PickevalError) -> int:
    """The process exit code for ``error``: the first family it belongs to, most specific first."""
    return next(code for family, code in _EXIT_CODES if isinstance(error, family))
