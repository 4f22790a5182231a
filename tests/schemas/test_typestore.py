"""pickeval_msgs: one set of .msg files registered into ROS 1 and ROS 2 typestores."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from pickeval.schemas.outcomes import Outcome
from pickeval.schemas.typestore import (
    ADDED_FIELDS,
    EARLIER_REVISIONS,
    earlier_typestore,
    msg_definitions,
    ros1_typestore,
    ros2_typestore,
    typestore_for,
)

NAMES = {
    "Segment",
    "SegmentArray",
    "PickCandidate",
    "PickCandidateArray",
    "PickAttempt",
    "PickOutcome",
    "SimTruth",
    "CandidateTruth",
}


def test_every_msg_file_is_registered_in_both_stores() -> None:
    assert {name.rsplit("/", 1)[1] for name in msg_definitions()} == NAMES
    for store in (ros1_typestore(), ros2_typestore()):
        for name in NAMES:
            assert f"pickeval_msgs/msg/{name}" in store.types


def test_outcome_constants_match_the_outcome_codes() -> None:
    msg = ros2_typestore().types["pickeval_msgs/msg/PickOutcome"]
    for outcome in Outcome:
        assert getattr(msg, outcome.name) == outcome.value


@pytest.mark.parametrize("ros_version", [1, 2])
def test_a_candidate_array_round_trips(ros_version: int) -> None:
    store = typestore_for(ros_version)
    t = store.types
    time = t["builtin_interfaces/msg/Time"](sec=5, nanosec=7)
    header = (
        t["std_msgs/msg/Header"](seq=1, stamp=time, frame_id="cam")
        if ros_version == 1
        else t["std_msgs/msg/Header"](stamp=time, frame_id="cam")
    )
    candidate = t["pickeval_msgs/msg/PickCandidate"](
        candidate_index=3,
        target_instance_id=9,
        pixel_u=10.5,
        pixel_v=20.25,
        point=t["geometry_msgs/msg/Point"](x=0.1, y=0.2, z=1.1),
        approach=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=1.0),
        wrist_rotation=0.5,
        cup_mask=0b1011,
        score=0.75,
    )
    msg = t["pickeval_msgs/msg/PickCandidateArray"](header=header, cell_id="c", candidates=[candidate])
    name = "pickeval_msgs/msg/PickCandidateArray"
    back: Any  # rosbags builds its message classes at run time: their fields are not known statically
    if ros_version == 1:
        back = store.deserialize_ros1(store.serialize_ros1(msg, name), name)
    else:
        back = store.deserialize_cdr(store.serialize_cdr(msg, name), name)
    (got,) = back.candidates
    assert (got.candidate_index, got.target_instance_id, got.cup_mask) == (3, 9, 0b1011)
    assert np.isclose(got.pixel_v, 20.25) and np.isclose(got.point.z, 1.1) and back.cell_id == "c"


def test_ros1_store_knows_tf_messages() -> None:
    assert "tf2_msgs/msg/TFMessage" in ros1_typestore().types


def test_unknown_ros_version_is_refused() -> None:
    with pytest.raises(ValueError, match="ros_version must be 1 or 2"):
        typestore_for(3)


@pytest.mark.parametrize("ros_version", [1, 2])
def test_added_fields_are_the_last_ones_and_the_earlier_revision_lacks_them(ros_version: int) -> None:
    current = typestore_for(ros_version)
    assert ADDED_FIELDS["pickeval_msgs/msg/PickAttempt"] == (
        ("tote_id",),
        ("propensity", "policy_epsilon", "policy_temperature"),
    )
    assert ADDED_FIELDS["pickeval_msgs/msg/SimTruth"][-1] == ("p_rider",)
    assert EARLIER_REVISIONS == 2
    for back in range(1, EARLIER_REVISIONS + 1):
        earlier = earlier_typestore(ros_version, back)
        for name, groups in ADDED_FIELDS.items():
            fields = [f[0] for f in current.fielddefs[name][1]]
            added = tuple(field for group in groups[-back:] for field in group)
            # Appended at the end: an older recorder's payload is a prefix of the current one's layout.
            assert tuple(fields[-len(added) :]) == added
            assert [f[0] for f in earlier.fielddefs[name][1]] == fields[: -len(added)]
        # Every other type is as it is now.
        for name in msg_definitions():
            if name not in ADDED_FIELDS:
                assert earlier.fielddefs[name] == current.fielddefs[name]
    with pytest.raises(ValueError, match="revisions_back"):
        earlier_typestore(ros_version, EARLIER_REVISIONS + 1)
