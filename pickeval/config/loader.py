"""The strict loader: data parsed from TOML (or given in Python) -> a checked frozen dataclass."""

from __future__ import annotations

import dataclasses
import datetime
import difflib
import enum
import functools
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import Annotated, Any, Literal, TypeVar, cast, get_args, get_origin, get_type_hints

from pickeval.config.toml_text import parse_toml, read_toml, to_dict, toml_value
from pickeval.errors import ConfigError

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
        if self.override_paths and self.origin:
            return f"{self.origin} with {self.overrides_origin}: "
        if self.override_paths:  # a checked replace of an instance: only the overrides can be wrong
            return f"{self.overrides_origin}: "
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
        data = to_dict(source)  # the messages name the overrides' origin, never the class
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
        raise ConfigError(f"{context.label}{prefix + ': ' if prefix else ''}{err}") from err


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
            msg = f"{dotted} must be an instance of {base.__name__}, got {_show(value)}"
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
    return str(value) if isinstance(value, str) else toml_value(value)


def _show(value: object) -> str:
    """The offending value as the file wrote it, cut short so that the message stays one line."""
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, datetime.date | datetime.time):  # TOML's own date-time values
        return f"{value.isoformat()} (a TOML date-time, not a string)"
    try:
        text = toml_value(value)
    except TypeError:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
