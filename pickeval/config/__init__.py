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

from pickeval.config.loader import Range, check_fields, load_config, loads_config
from pickeval.config.toml_text import dumps_toml, parse_toml, read_toml, to_dict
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
