"""Strict configs: TOML -> frozen dataclass, and back, with one error class for every setting.

Every config of pickeval (a cell, a topic map, the feature settings, later a model) is a frozen dataclass
read by `load_config`. A field's Python type is its contract; the loader refuses whatever the type does
not allow instead of coercing it, because a config that loads with a silently changed value is worse
than one that does not load:

- unknown fields (with the closest known name), missing required fields;
- wrong types: ``true`` for an int (bool is not an int here), ``612.5`` or ``"big"`` for an int, ``7``
  for a string; an int is accepted for a float;
- numbers out of the field's `Range` (``crop_size: Annotated[int, Range(16, 2048)]``); floats must be
  finite, so NaN, inf and ``1e300`` never reach the code;
- values outside a ``Literal[...]`` or an ``Enum``.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``Path``, ``Literal``, ``Enum``, nested
dataclasses (TOML tables), ``tuple``/``list`` of supported types, ``dict[str, X]`` and ``X | None``.

Every message is one line naming the file (or the origin of an override), the dotted field, the value and
what is allowed. Cross-field rules stay in ``__post_init__``; they raise `ConfigError` and the loader
adds the file name. Dataclasses call `check_fields` first in ``__post_init__`` so that direct
construction and ``dataclasses.replace`` obey the same types and ranges as a file.

`dumps_toml` writes a config back so that ``loads_config(type(c), dumps_toml(c)) == c``.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import functools
import math
import re
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import Annotated, Any, Literal, TypeVar, cast, get_args, get_origin, get_type_hints

from pickeval.errors import ConfigError

__all__ = [
    "ConfigError",
    "Range",
    "check_fields",
    "dumps_toml",
    "load_config",
    "loads_config",
    "parse_toml",
    "read_toml",
    "to_dict",
]

T = TypeVar("T")


@dataclass(frozen=True)
class Range:
    """The allowed interval of a numeric field: ``Annotated[float, Range(0, 1)]``.

    Bounds are inclusive unless ``min_open`` / ``max_open``; ``None`` leaves a side unbounded (floats are
    still refused when not finite).
    """

    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False

    def contains(self, value: float) -> bool:
        if self.min is not None and (value <= self.min if self.min_open else value < self.min):
            return False
        return not (self.max is not None and (value >= self.max if self.max_open else value > self.max))

    def describe(self, *, integer: bool) -> str:
        lo, hi = _number(self.min), _number(self.max)
        if self.min is not None and self.max is not None:
            if integer and not (self.min_open or self.max_open):
                return f"in {lo}..{hi}"
            return f"in {'(' if self.min_open else '['}{lo}, {hi}{')' if self.max_open else ']'}"
        if self.min is not None:
            return f"{'>' if self.min_open else '>='} {lo}"
        if self.max is not None:
            return f"{'<' if self.max_open else '<='} {hi}"
        return "finite"


def _number(value: float | None) -> str:
    if value is None:
        return ""
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else repr(value)


# --- reading TOML -----------------------------------------------------------------------------------


def parse_toml(text: str, *, origin: str) -> dict[str, Any]:
    """Parse TOML text; a syntax error names ``origin`` and the line (tomllib puts it in the message)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = f"{origin}: not valid TOML: {err}"
        raise ConfigError(msg) from err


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


# --- loading ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Context:
    origin: str | None  # None: direct construction, the message names Class.field instead
    overrides_origin: str = "overrides"
    override_paths: frozenset[str] = frozenset()

    def where(self, dotted: str) -> str:
        """The message prefix for a problem at ``dotted``: the file, or the origin of the override."""
        for path in self.override_paths:
            if dotted == path or dotted.startswith(path + ".") or path.startswith(dotted + "."):
                return f"{self.overrides_origin}: "
        return f"{self.origin}: " if self.origin else ""

    @property
    def label(self) -> str:
        """The prefix of a cross-field error, which may involve both the file and the overrides."""
        if self.override_paths:
            return f"{self.origin} with {self.overrides_origin}: "
        return f"{self.origin}: " if self.origin else ""


_CHECK = _Context(origin=None)


def load_config(
    cls: type[T],
    source: Path | str | Mapping[str, object] | T,
    *,
    overrides: Mapping[str, object] | None = None,
    origin: str | None = None,
    overrides_origin: str = "overrides",
    table: str | None = None,
) -> T:
    """Build the frozen dataclass ``cls`` from a TOML file (``Path`` or ``str``), parsed data, or an
    instance of ``cls`` (then ``overrides`` make a checked copy, like ``dataclasses.replace``).

    ``overrides`` win over the source; keys may be dotted (``"camera.width"``) and a value replaces the
    whole field. Errors name ``origin`` (default: the file) or, for an overridden field,
    ``overrides_origin`` ("command line"). With ``table``, the fields may sit under that top-level table
    of the source (``[features]``) instead of at the top level.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        msg = f"load_config needs a dataclass type, got {cls!r}"
        raise TypeError(msg)
    data: Mapping[str, object]
    if isinstance(source, str | PurePath):
        data = read_toml(Path(source))
        origin = origin or str(source)
    elif isinstance(source, cls):
        data = to_dict(source)
        origin = origin or cls.__name__
    elif isinstance(source, Mapping):
        data = source
        origin = origin or "<mapping>"
    else:
        msg = f"load_config reads a path, a mapping or a {cls.__name__}, got {type(source).__name__}"
        raise TypeError(msg)
    prefix = ""
    if table is not None and table in data:
        inner = data[table]
        if not isinstance(inner, Mapping):
            msg = f"{origin}: {table} must be a table, got {_show(inner)}"
            raise ConfigError(msg)
        others = sorted(str(k) for k in data if k != table)
        if others:
            msg = f"{origin}: {others[0]} is outside [{table}]; put every setting under [{table}]"
            raise ConfigError(msg)
        data, prefix = inner, table
    paths: frozenset[str] = frozenset()
    if overrides:
        data, paths = _apply_overrides(data, overrides)
        paths = frozenset(_join(prefix, p) for p in paths)
    context = _Context(origin=origin, overrides_origin=overrides_origin, override_paths=paths)
    return cast("T", _build(cls, data, prefix, context))


def loads_config(cls: type[T], text: str, *, origin: str = "<string>") -> T:
    """Build ``cls`` from TOML text (the inverse of `dumps_toml`)."""
    return load_config(cls, parse_toml(text, origin=origin), origin=origin)


def _apply_overrides(
    data: Mapping[str, object], overrides: Mapping[str, object]
) -> tuple[dict[str, object], frozenset[str]]:
    merged: dict[str, object] = dict(data)
    for key, value in overrides.items():
        *parents, leaf = key.split(".")
        node = merged
        for part in parents:
            child = node.get(part)
            # Copy each table on the way so that the caller's data stays as it was.
            node[part] = child = dict(child) if isinstance(child, Mapping) else {}
            node = child
        node[leaf] = value
    return merged, frozenset(overrides)


@dataclass(frozen=True)
class _Field:
    name: str
    hint: Any
    required: bool


@functools.cache
def _fields(cls: type) -> tuple[_Field, ...]:
    hints = get_type_hints(cls, include_extras=True)
    return tuple(
        _Field(
            f.name,
            hints[f.name],
            f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING,
        )
        for f in dataclasses.fields(cls)
        if f.init
    )


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _build(cls: type, data: Mapping[str, object], prefix: str, context: _Context) -> object:
    spec = {f.name: f for f in _fields(cls)}
    where = f"[{prefix}]" if prefix else "the top level"
    for key in data:
        if key not in spec:
            dotted = _join(prefix, str(key))
            close = difflib.get_close_matches(str(key), list(spec), n=1)
            hint = f" (did you mean {_join(prefix, close[0])}?)" if close else ""
            msg = f"{context.where(dotted)}unknown field {dotted}{hint}; fields of {where}: {', '.join(spec)}"
            raise ConfigError(msg)
    kwargs: dict[str, object] = {}
    for name, f in spec.items():
        dotted = _join(prefix, name)
        if name in data:
            kwargs[name] = _convert(f.hint, data[name], dotted, context)
        elif f.required:
            msg = f"{context.where(dotted)}missing field {dotted}: give {_describe(f.hint)}"
            raise ConfigError(msg)
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise ConfigError(f"{context.label}{err}") from err
    except ValueError as err:  # a stray ValueError of a __post_init__ is still a bad setting
        raise ConfigError(f"{context.label}{prefix or cls.__name__}: {err}") from err


def check_fields(config: object) -> None:
    """Check every field of a dataclass instance against its type and `Range`; call it first in
    ``__post_init__``. Normalises in place what the loader would (an int in a float field becomes a float,
    a list in a tuple field a tuple), so equal settings compare equal however they were made."""
    cls: type = type(config)
    for f in _fields(cls):
        value = getattr(config, f.name)
        converted = _convert(f.hint, value, f"{cls.__name__}.{f.name}", _CHECK)
        if converted is not value:
            object.__setattr__(config, f.name, converted)


def _unwrap(hint: Any) -> tuple[Any, Range | None]:
    if get_origin(hint) is Annotated:
        base, *extras = get_args(hint)
        ranges = [e for e in extras if isinstance(e, Range)]
        return base, ranges[0] if ranges else None
    return hint, None


def _optional_arm(hint: Any) -> Any | None:
    """``X`` for ``X | None``; None for any other type."""
    if get_origin(hint) in (typing.Union, types.UnionType):
        arms = [a for a in get_args(hint) if a is not type(None)]
        if len(arms) != 1:
            msg = f"config fields support only 'X | None' unions, got {hint!r}"
            raise TypeError(msg)
        return arms[0]
    return None


def _fail(context: _Context, dotted: str, hint: Any, value: object) -> ConfigError:
    return ConfigError(f"{context.where(dotted)}{dotted} must be {_describe(hint)}, got {_show(value)}")


def _convert(hint: Any, value: object, dotted: str, context: _Context) -> object:
    arm = _optional_arm(hint)
    if arm is not None:
        return None if value is None else _convert(arm, value, dotted, context)
    base, bounds = _unwrap(hint)
    origin = get_origin(base)
    if origin is Literal:
        if any(value == v and type(value) is type(v) for v in get_args(base)):
            return value
        raise _fail(context, dotted, hint, value)
    if isinstance(base, type) and issubclass(base, enum.Enum):
        if isinstance(value, base):
            return value
        try:
            return base(value)
        except ValueError:
            raise _fail(context, dotted, hint, value) from None
    if isinstance(base, type) and dataclasses.is_dataclass(base):
        if isinstance(value, base):
            return value
        if context is _CHECK:  # built in Python: a nested config must be built (and checked) already
            msg = f"{dotted} must be a {base.__name__}, got {_show(value)}"
            raise ConfigError(msg)
        if isinstance(value, Mapping):
            return _build(base, value, dotted, context)
        raise _fail(context, dotted, hint, value)
    if origin in (tuple, list):
        return _convert_sequence(base, value, dotted, context)
    if origin is dict:
        value_type = get_args(base)[1]
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise _fail(context, dotted, hint, value)
        return {k: _convert(value_type, v, f"{dotted}.{k}", context) for k, v in value.items()}
    return _convert_scalar(base, bounds, hint, value, dotted, context)


def _convert_sequence(base: Any, value: object, dotted: str, context: _Context) -> object:
    if not isinstance(value, list | tuple):
        raise _fail(context, dotted, base, value)
    args = get_args(base)
    if get_origin(base) is list or (len(args) == 2 and args[1] is Ellipsis):
        items = [_convert(args[0], v, f"{dotted}[{i}]", context) for i, v in enumerate(value)]
    else:
        if len(value) != len(args):
            raise _fail(context, dotted, base, value)
        items = [
            _convert(a, v, f"{dotted}[{i}]", context)
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        ]
    return items if get_origin(base) is list else tuple(items)


def _convert_scalar(
    base: Any, bounds: Range | None, hint: Any, value: object, dotted: str, context: _Context
) -> object:
    converted: object
    if base is bool:
        ok, converted = isinstance(value, bool), value
    elif base is int:
        ok, converted = isinstance(value, int) and not isinstance(value, bool), value
    elif base is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        try:
            converted = float(value) if ok else value  # type: ignore[arg-type]
        except OverflowError:  # an int beyond any float
            ok, converted = False, value
        ok = ok and math.isfinite(cast("float", converted))
    elif base is str:
        ok, converted = isinstance(value, str), value
    elif isinstance(base, type) and issubclass(base, PurePath):
        ok = isinstance(value, str | PurePath)
        converted = base(value) if ok else value  # type: ignore[arg-type]
    else:
        msg = f"config field {dotted} has an unsupported type {hint!r}"
        raise TypeError(msg)
    if not ok or (bounds is not None and not bounds.contains(cast("float", converted))):
        raise _fail(context, dotted, hint, value)
    return converted


def _describe(hint: Any) -> str:
    arm = _optional_arm(hint)
    if arm is not None:
        return _describe(arm)
    base, bounds = _unwrap(hint)
    origin = get_origin(base)
    if origin is Literal:
        return "one of " + ", ".join(_plain(v) for v in get_args(base))
    if isinstance(base, type) and issubclass(base, enum.Enum):
        return "one of " + ", ".join(_plain(m.value) for m in base)
    if isinstance(base, type) and dataclasses.is_dataclass(base):
        return f"a table (fields: {', '.join(f.name for f in _fields(base))})"
    if origin in (tuple, list):
        args = get_args(base)
        if origin is list or (len(args) == 2 and args[1] is Ellipsis):
            return f"a list, each {_describe(args[0])}"
        return f"a list of {len(args)} values ({'; '.join(_describe(a) for a in args)})"
    if origin is dict:
        return f"a table, each value {_describe(get_args(base)[1])}"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    text = names.get(base, "a path (string)")
    if bounds is not None:
        return f"{text} {bounds.describe(integer=base is int)}"
    return f"{text} (finite)" if base is float else text


def _plain(value: object) -> str:
    return str(value) if isinstance(value, str) else _toml_value(value)


def _show(value: object) -> str:
    """The offending value as the file wrote it, cut short so that the message stays one line."""
    if isinstance(value, Mapping):
        return "a table"
    try:
        text = _toml_value(value)
    except TypeError:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# --- writing ----------------------------------------------------------------------------------------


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
    lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in values)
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


def _toml_value(value: object) -> str:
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
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    msg = f"cannot write {value!r} as a TOML value"
    raise TypeError(msg)
