from __future__ import annotations

from typing import TYPE_CHECKING, Any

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
