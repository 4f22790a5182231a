"""TOML text in and out: parse a config file with one-line errors, write a config's values back."""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any, cast

from pickeval.errors import ConfigError

MAX_TOML_DEPTH = 32
"""The deepest nesting of arrays and tables a config may hold; pickeval's own need four."""


def parse_toml(text: str, *, origin: str) -> dict[str, Any]:
    """Parse TOML text; a syntax error names ``origin`` and the line (tomllib puts it in the message).

    Arrays or tables nested deeper than `MAX_TOML_DEPTH` are refused: tomllib recurses once per level
    (100,000 ``[`` raise ``RecursionError``), and so would every reader of the values after it."""
    too_deep = (
        f"{origin}: arrays or tables nested more than {MAX_TOML_DEPTH} deep; "
        "a config needs a few levels: flatten the value"
    )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = f"{origin}: not valid TOML: {err}"
        raise ConfigError(msg) from err
    except RecursionError as err:
        raise ConfigError(too_deep) from err
    if _depth(data) > MAX_TOML_DEPTH:
        raise ConfigError(too_deep)
    return data


def _depth(value: object) -> int:
    """How deep arrays and tables nest in ``value`` (the document's own table is 1, a scalar 0),
    walked without recursion."""
    deepest = 0
    todo: list[tuple[object, int]] = [(value, 0)]
    while todo:
        item, level = todo.pop()
        if isinstance(item, Mapping | list):
            deepest = max(deepest, level + 1)
            todo += [(v, level + 1) for v in (item.values() if isinstance(item, Mapping) else item)]
    return deepest


def read_toml(path: Path | str, *, what: str = "config file") -> dict[str, Any]:
    """Read and parse a TOML file; ``what`` names the kind of file in errors ("topic map")."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        msg = f"{path}: cannot read the {what}: file not found"
        raise ConfigError(msg) from err
    except OSError as err:
        msg = f"{path}: cannot read the {what}: {err.strerror}"
        raise ConfigError(msg) from err
    except UnicodeDecodeError as err:
        msg = f"{path}: cannot read the {what}: not UTF-8 text (byte {err.start})"
        raise ConfigError(msg) from err
    return parse_toml(text, origin=str(path))


def to_dict(config: object) -> dict[str, object]:
    """The fields of a config dataclass as plain TOML values: tables, lists, scalars, None."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        msg = f"to_dict needs a dataclass instance, got {config!r}"
        raise TypeError(msg)
    return {f.name: _plain_value(getattr(config, f.name)) for f in dataclasses.fields(config) if f.init}


def _plain_value(value: object) -> object:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_dict(value)
    if isinstance(value, enum.Enum):
        return _plain_value(value.value)
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, list | tuple):
        return [_plain_value(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain_value(v) for k, v in value.items()}
    return value


def dumps_toml(config: object, *, comment: str | None = None) -> str:
    """TOML text of a config that `load_config` reads back equal. Fields that are None are left out
    (TOML has no null), so an ``X | None`` field must default to None to round-trip."""
    lines = [f"# {line}".rstrip() for line in comment.splitlines()] if comment else []
    _write_table(to_dict(config), [], lines)
    return "\n".join(lines) + "\n"


def _write_table(table: Mapping[str, object], path: list[str], lines: list[str]) -> None:
    values = [(k, v) for k, v in table.items() if v is not None and not isinstance(v, Mapping)]
    tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    if path and (values or not tables):  # a table holding only tables needs no header of its own
        if lines:
            lines.append("")
        lines.append(f"[{'.'.join(_toml_key(p) for p in path)}]")
    lines.extend(f"{_toml_key(k)} = {toml_value(v)}" for k, v in values)
    for key, sub in tables:
        _write_table(cast("Mapping[str, object]", sub), [*path, key], lines)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_string(text: str) -> str:
    out = []
    for char in text:
        if char in _ESCAPES:
            out.append(_ESCAPES[char])
        elif ord(char) < 0x20 or ord(char) == 0x7F:  # TOML strings must escape control characters
            out.append(f"\\u{ord(char):04X}")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def toml_value(value: object) -> str:
    value = _plain_value(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    msg = f"cannot write {value!r} as a TOML value"
    raise TypeError(msg)
