"""Message types of a log: normalised names, definitions resolved in order of trust, decoding.

Resolution order for a type: the definition embedded in the log (the writer's own truth), then
``pickeval_msgs`` (:mod:`pickeval.schemas.typestore`), then the ROS distribution stores shipped with
rosbags. A type that none of them defines is not an error for the whole log: its messages are handed
on as raw bytes and the reason is kept, so a log with one exotic topic still reads. A ``pickeval_msgs``
message that its current definition cannot read, in a log that embeds no definition of it, is read by
the type's earlier revision (an older recorder's, before fields were added to it).
"""

from __future__ import annotations

import re
from functools import cache, lru_cache
from typing import TYPE_CHECKING, Any, cast

from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore

from pickeval.errors import DecodeError
from pickeval.logs.raw import CODEC_CDR, CODEC_ROS1, Definition
from pickeval.schemas.typestore import ADDED_FIELDS, earlier_typestore, ros1_typestore, ros2_typestore

if TYPE_CHECKING:
    from collections.abc import Iterator

    from rosbags.interfaces.typing import FieldDesc, Typesdict
    from rosbags.typesys.store import Typestore

_IDL_SEPARATOR = "=" * 80 + "\n"
_SERVICE_EVENT = re.compile(r"^(?P<pkg>[^/]+)/srv/(?P<name>[^/]+)_Event$")
_SERVICE_EVENT_INFO = "service_msgs/msg/ServiceEventInfo"
# ROS 2 stores tried after pickeval's own (Humble); newer ones add e.g. service_msgs for service events.
_ROS2_FALLBACKS = (Stores.ROS2_JAZZY, Stores.ROS2_KILTED, Stores.ROS2_IRON, Stores.ROS2_FOXY)


def normalise_msgtype(name: str) -> str:
    """``sensor_msgs/Image``, ``sensor_msgs::msg::dds_::Image_`` -> ``sensor_msgs/msg/Image``."""
    name = name.strip()
    if "::" in name:  # DDS type name, as some MCAP writers record it
        parts = [p for p in name.split("::") if p and p != "dds_"]
        if parts and parts[-1].endswith("_"):
            parts[-1] = parts[-1][:-1]
    else:
        parts = [p for p in name.split("/") if p]
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return "/".join(parts)


def _referenced_types(desc: FieldDesc) -> list[str]:
    kind, detail = desc
    if kind == Nodetype.NAME:
        return [str(detail)]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        element = cast("FieldDesc", detail[0])  # arrays nest one element description
        return _referenced_types(element)
    return []


def dependencies(fielddefs: Typesdict, name: str) -> list[str]:
    """Type names used by ``name``'s fields (direct only)."""
    _, fields = fielddefs[name]
    return [ref for _, desc in fields for ref in _referenced_types(desc)]


def _service_event_types(msgtype: str, text: str) -> Typesdict:
    """Types of a ``pkg/srv/Name_Event`` whose embedded definition is the ``.srv`` text.

    rosbag2 records service events with the service's request/response definition, not the event's
    own; the event wraps them as ``ServiceEventInfo info, Request[<=1] request, Response[<=1] response``.
    """
    match = _SERVICE_EVENT.match(msgtype)
    if not match:
        return {}
    pkg, name = match["pkg"], match["name"]
    main, _, deps = text.partition(_IDL_SEPARATOR)
    lines = main.splitlines()
    if "---" not in (line.strip() for line in lines):
        return {}
    cut = next(i for i, line in enumerate(lines) if line.strip() == "---")
    dep_text = (_IDL_SEPARATOR + deps) if deps else ""
    typs: Typesdict = {}
    for part, body in (("Request", lines[:cut]), ("Response", lines[cut + 1 :])):
        # rosbags rewrites ``pkg/srv/X`` names to ``pkg/srv/msg/X``: parse under a msg name, then rename.
        placeholder = f"{pkg}/msg/{name}_{part}"
        parsed = get_types_from_msg("\n".join(body) + "\n" + dep_text, placeholder)
        typs.update({k: v for k, v in parsed.items() if k != placeholder})
        typs[f"{pkg}/srv/{name}_{part}"] = parsed[placeholder]
    typs[msgtype] = (
        [],
        [
            ("info", (Nodetype.NAME, _SERVICE_EVENT_INFO)),
            ("request", (Nodetype.SEQUENCE, ((Nodetype.NAME, f"{pkg}/srv/{name}_Request"), 1))),
            ("response", (Nodetype.SEQUENCE, ((Nodetype.NAME, f"{pkg}/srv/{name}_Response"), 1))),
        ],
    )
    return typs


def parse_definition(msgtype: str, definition: Definition) -> Typesdict:
    """Types defined by an embedded definition; raises ``TypesysError``/``ValueError`` if unparsable."""
    if definition.format == "msg":
        if _SERVICE_EVENT.match(msgtype) and (event := _service_event_types(msgtype, definition.text)):
            return event
        return get_types_from_msg(definition.text, msgtype)
    if definition.format == "idl":
        text = definition.text
        if text.startswith(f"{_IDL_SEPARATOR}IDL: "):
            typs: Typesdict = {}
            for section in text.split(_IDL_SEPARATOR)[1:]:
                _, idl = section.split("\n", 1)
                typs.update(get_types_from_idl(idl))
            return typs
        return get_types_from_idl(text)
    return {}


@cache
def _ros2_fallback_stores() -> list[Typestore]:
    # Only read from (types are copied into a log's own store), so one set serves every log.
    return [get_typestore(s) for s in _ROS2_FALLBACKS]


@lru_cache(maxsize=512)
def _own_definition_text(ros_version: int, msgtype: str) -> str | None:
    """The ``msg`` text (with its dependencies) that pickeval's store for ``ros_version`` writes."""
    store = ros1_typestore() if ros_version == 1 else ros2_typestore()
    try:
        return store.generate_msgdef(msgtype, ros_version=ros_version)[0]
    except (TypesysError, KeyError, ValueError):
        return None


class TypeResolver:
    """Builds one typestore for a log from its embedded definitions and the fallback stores."""

    def __init__(self, ros_version: int) -> None:
        self.ros_version = ros_version
        self.store: Typestore = get_typestore(Stores.EMPTY)
        self.unresolved: dict[str, str] = {}  # msgtype -> why its messages cannot be decoded
        self._resolved: set[str] = set()
        self._embedded: set[str] = set()  # types registered from a definition the log embeds
        self._embedded_errors: dict[str, str] = {}

    def _own(self) -> Typestore:
        return ros1_typestore() if self.ros_version == 1 else ros2_typestore()

    def _fallbacks(self) -> Iterator[Typestore]:
        """pickeval's own store, then (ROS 2) the distribution stores, each built when first asked:
        building those costs 0.17 s, and a log whose types are all in the own store never needs them."""
        yield self._own()
        if self.ros_version != 1:
            yield from _ros2_fallback_stores()

    def add_definition(self, msgtype: str, definition: Definition) -> None:
        """Register the types of an embedded definition; a broken one is remembered, not raised."""
        if definition.format == "none" or msgtype in self.store.fielddefs:
            return
        try:
            typs = self._known_types(msgtype, definition) or parse_definition(msgtype, definition)
        except (TypesysError, ValueError, KeyError, IndexError) as err:
            self._embedded_errors[msgtype] = f"embedded {definition.format} definition does not parse: {err}"
            return
        # Types already known keep their first definition (several connections embed the same deps).
        fresh = {k: v for k, v in typs.items() if k not in self.store.fielddefs}
        try:
            self.store.register(fresh)
        except TypesysError as err:
            self._embedded_errors[msgtype] = f"embedded definition conflicts with another: {err}"
            return
        self._embedded.add(msgtype)

    def _known_types(self, msgtype: str, definition: Definition) -> Typesdict | None:
        """The types of ``definition`` if it is, word for word, the text pickeval's own store writes for
        ``msgtype`` (as logs written with rosbags embed): parsing it gives these very types, 10x slower.
        """
        own = self._own()
        if definition.format != "msg" or msgtype not in own.fielddefs:
            return None
        if _own_definition_text(self.ros_version, msgtype) != definition.text:
            return None
        todo, typs = [msgtype], {}
        while todo:
            name = todo.pop()
            if name not in typs:
                typs[name] = own.fielddefs[name]
                todo.extend(dependencies(own.fielddefs, name))
        return typs

    def _fill_from_fallbacks(self, name: str) -> bool:
        for fallback in self._fallbacks():
            if name not in fallback.fielddefs:
                continue
            todo, typs = [name], {}
            while todo:
                current = todo.pop()
                if current in typs or current in self.store.fielddefs:
                    continue
                if current not in fallback.fielddefs:
                    break
                typs[current] = fallback.fielddefs[current]
                todo.extend(dependencies(fallback.fielddefs, current))
            else:
                self.store.register(typs)
                return True
        return False

    def resolve(self, msgtype: str) -> str | None:
        """Make ``msgtype`` decodable; None when it is, else the reason it is not."""
        if msgtype in self._resolved:
            return None
        if msgtype in self.unresolved:
            return self.unresolved[msgtype]
        todo, seen = [msgtype], set()
        while todo:
            name = todo.pop()
            if name in seen:
                continue
            seen.add(name)
            if name not in self.store.fielddefs and not self._fill_from_fallbacks(name):
                where = "" if name == msgtype else f" (used by {msgtype})"
                embedded = self._embedded_errors.get(msgtype)
                reason = (
                    f"no definition of {name}{where}: not embedded in the log"
                    + (f" ({embedded})" if embedded else "")
                    + ", not in pickeval_msgs nor in the ROS distribution stores"
                )
                self.unresolved[msgtype] = reason
                return reason
            todo.extend(dependencies(self.store.fielddefs, name))
        self._resolved.add(msgtype)
        return None

    def decode(self, data: bytes | memoryview, msgtype: str, codec: str) -> Any:
        """Deserialise one payload; raises on a payload that does not fit its type."""
        try:
            return _deserialize(self.store, data, msgtype, codec)
        except Exception as err:
            # Not embedded, so read by pickeval's current definition: an older recorder's message ends
            # where the fields added since begin. An earlier revision reads it (newest first, the
            # payload of an older one is shorter); else the error stands.
            if msgtype not in ADDED_FIELDS or msgtype in self._embedded:
                raise
            for back in range(1, len(ADDED_FIELDS[msgtype]) + 1):
                try:
                    return _deserialize(earlier_typestore(self.ros_version, back), data, msgtype, codec)
                except Exception:  # the next older revision may read it
                    continue
            raise err from None


def _deserialize(store: Typestore, data: bytes | memoryview, msgtype: str, codec: str) -> Any:
    if codec == CODEC_CDR:
        return store.deserialize_cdr(data, msgtype)
    if codec == CODEC_ROS1:
        return store.deserialize_ros1(data, msgtype)
    msg = f"codec {codec!r} is not ROS data; the typestore decodes only {CODEC_CDR!r} and {CODEC_ROS1!r}"
    raise DecodeError(msg)


@lru_cache(maxsize=32)
def shared_resolver(ros_version: int, definitions: tuple[tuple[str, Definition], ...]) -> TypeResolver:
    """A resolver with ``definitions`` (msgtype, embedded definition) added in order, shared by every
    log that embeds the same ones.

    Sharing is safe: what a resolver decodes depends only on the definitions added (first one wins)
    and the fixed fallback stores, and resolving one type never changes how another decodes.
    """
    resolver = TypeResolver(ros_version)
    for msgtype, definition in definitions:
        resolver.add_definition(msgtype, definition)
    return resolver
