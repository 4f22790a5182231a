from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pickeval.logs import msgtypes
from pickeval.logs.msgtypes import shared_resolver
from pickeval.logs.raw import CODEC_CDR, Definition
from pickeval.logs.reader import open_log
from pickeval.schemas.typestore import ros2_typestore
from tests.support.logs import ATTEMPT, write_ros1_bag, write_ros2_bag

if TYPE_CHECKING:
    from pathlib import Path

    import pytest

ONE = Definition("msg", "int32 a\n")
TWO = Definition("msg", "int32 a\nint32 b\n")


def test_logs_with_the_same_definitions_share_one_typestore(tmp_path: Path) -> None:
    first, second = (write_ros2_bag(tmp_path / name) for name in ("a", "b"))
    ros1 = write_ros1_bag(tmp_path / "c.bag")
    with open_log(first.path) as a, open_log(second.path) as b, open_log(ros1.path) as c:
        assert a.typestore_for(ATTEMPT) is b.typestore_for(ATTEMPT)
        assert c.typestore_for(ATTEMPT) is not a.typestore_for(ATTEMPT)  # ROS 1 is decoded apart
        for src, log in ((a, first), (b, second), (c, ros1)):
            attempts = [m.message.attempt_id for m in src.messages([ATTEMPT])]
            assert attempts == log.payloads[ATTEMPT]


def test_a_shared_resolver_decodes_with_its_own_definitions() -> None:
    one = shared_resolver(2, (("test_msgs/msg/Pair", ONE),))
    two = shared_resolver(2, (("test_msgs/msg/Pair", TWO),))
    assert one is shared_resolver(2, (("test_msgs/msg/Pair", Definition("msg", "int32 a\n")),))
    assert two is not one
    assert one.resolve("test_msgs/msg/Pair") is None and two.resolve("test_msgs/msg/Pair") is None
    pair = two.store.types["test_msgs/msg/Pair"](a=3, b=4)
    data = two.store.serialize_cdr(pair, "test_msgs/msg/Pair")
    assert two.decode(data, "test_msgs/msg/Pair", CODEC_CDR).b == 4
    assert one.decode(data[:8], "test_msgs/msg/Pair", CODEC_CDR).a == 3
    assert not hasattr(one.decode(data[:8], "test_msgs/msg/Pair", CODEC_CDR), "b")


def test_a_definition_as_pickeval_writes_it_is_taken_without_parsing(monkeypatch: pytest.MonkeyPatch) -> None:
    name = "pickeval_msgs/msg/PickOutcome"
    own = ros2_typestore()
    text = own.generate_msgdef(name, ros_version=2)[0]
    parsed: list[str] = []
    parse = msgtypes.parse_definition

    def counting(msgtype: str, definition: Definition) -> Any:
        parsed.append(msgtype)
        return parse(msgtype, definition)

    monkeypatch.setattr(msgtypes, "parse_definition", counting)
    same = msgtypes.TypeResolver(2)
    same.add_definition(name, Definition("msg", text))
    assert parsed == []
    assert same.resolve(name) is None
    assert same.store.fielddefs[name] == own.fielddefs[name]
    assert same.store.fielddefs["std_msgs/msg/Header"] == own.fielddefs["std_msgs/msg/Header"]

    # Any other text is parsed, and wins over pickeval's own definition of the type.
    other = msgtypes.TypeResolver(2)
    other.add_definition(name, Definition("msg", "uint8 code\nstring code_name\n"))
    assert parsed == [name]
    assert [f for f, _ in other.store.fielddefs[name][1]] == ["code", "code_name"]


def _sim_truth_store_without(lines_from: str | None) -> Any:
    """A ROS 2 store whose SimTruth is cut before the line starting ``lines_from`` (None: kept whole):
    what an older recorder registered, built from the text alone."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from pickeval.schemas.typestore import msg_definitions

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in msg_definitions().items():
        if name.endswith("/SimTruth"):
            lines = text.splitlines()
            if lines_from is not None:
                lines = lines[: next(k for k, line in enumerate(lines) if line.startswith(lines_from))]
            text = "\n".join(lines)
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def test_sim_truth_of_every_earlier_revision_decodes_without_embedded_definitions() -> None:
    # Format 1 (no hidden properties), format 2 (no p_rider), and the current one: a log that embeds no
    # definition (rosbag2 before Iron) is read by pickeval's own, then by its earlier revisions.
    truth = "pickeval_msgs/msg/SimTruth"
    older = {
        "format 1": _sim_truth_store_without("# Hidden properties"),
        "format 2": _sim_truth_store_without("# What geometry decides"),
        "format 3": _sim_truth_store_without(None),
    }
    resolver = msgtypes.TypeResolver(2)
    assert resolver.resolve(truth) is None
    for revision, store in older.items():
        t = store.types
        fields = {name for name, _ in store.fielddefs[truth][1]}
        values: dict[str, Any] = {
            "header": t["std_msgs/msg/Header"](
                stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="x"
            ),
            "cell_id": "c",
            "attempt_id": 4,
            "target_item": 2,
            "cup_seal": np.array([0.5], np.float32),
            "cup_item": np.array([2], np.uint32),
            "lifted_items": np.array([], np.uint32),
            "code_name": "success",
        }
        for name in fields - values.keys():
            values[name] = 1 if name == "target_class" else 0.25
        payload = bytes(store.serialize_cdr(t[truth](**values), truth))
        message = resolver.decode(payload, truth, CODEC_CDR)
        assert message.attempt_id == 4 and message.p_success == 0.25, revision
        assert hasattr(message, "porosity") == (revision != "format 1"), revision
        assert hasattr(message, "p_rider") == (revision == "format 3"), revision
