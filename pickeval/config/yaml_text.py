"""YAML text in, with no aliases: every YAML document pickeval reads (a rosbag2 ``metadata.yaml``).

An alias (``*a``) repeats a node anchored earlier (``&a``). The parsed value shares the node, but
anything that walks it (a check of its types, its ``repr`` in an error message) walks every repeat:
600 bytes of aliases of aliases are a billion leaves (80 s and 2.8 GB before a ``MemoryError``). No
recorder writes aliases, so a document with one is refused at the first alias, before anything is
built from it; nesting is bounded too (a deep one would exhaust the stack).
"""

from __future__ import annotations

from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.composer import Composer, MaxDepthExceededError
from ruamel.yaml.error import YAMLError
from ruamel.yaml.events import AliasEvent

from pickeval.errors import ConfigError

__all__ = ["MAX_YAML_DEPTH", "YamlRefusedError", "load_yaml"]

MAX_YAML_DEPTH = 64
"""The deepest nesting of mappings and lists a document may hold; metadata.yaml needs five."""


class YamlRefusedError(ConfigError, YAMLError):
    """A document pickeval does not read (an alias, too deep a nesting); the message is one line.
    A ``YAMLError`` too, so that a reader's handler of unparsable YAML handles it."""


class _NoAliasComposer(Composer):
    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.parser.check_event(AliasEvent):
            event = self.parser.peek_event()
            msg = (
                f"line {event.start_mark.line + 1} holds the YAML alias *{event.anchor}; pickeval reads "
                "YAML without anchors and aliases (they can repeat a value a billion times): write it out"
            )
            raise YamlRefusedError(msg)
        return super().compose_node(parent, index)


def load_yaml(text: str) -> Any:
    """The value of the YAML document ``text`` (safe types only). Raises :class:`YamlRefusedError`
    at the first alias or past `MAX_YAML_DEPTH` levels, and ruamel's ``YAMLError`` for text that is
    not YAML."""
    # The pure-Python loader: the C one composes aliases without the composer above.
    yaml = YAML(typ="safe", pure=True)
    yaml.Composer = _NoAliasComposer
    yaml.max_depth = MAX_YAML_DEPTH
    try:
        return yaml.load(text)
    except MaxDepthExceededError as err:
        line = err.problem_mark.line + 1 if err.problem_mark is not None else "?"
        msg = f"line {line} nests mappings or lists more than {MAX_YAML_DEPTH} deep; flatten the document"
        raise YamlRefusedError(msg) from err
