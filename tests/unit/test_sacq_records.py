"""The typed SAC-Q records (``skillgraph_interfaces/msg/Sacq*``) and the legacy labelled ones read alike.

``skillgraph.wire.sacq.parse_record`` takes rclpy's typed message, rosbags' deserialised
dataclass of it, or an older bag's labelled ``std_msgs/Float64MultiArray``, and gives one
``(values, data)``; a malformed typed record is refused with what and where. A bag of the
typed records and a legacy bag of the same trajectory rebuild the same episodes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from msgs_py import convert, sacq_msgs
from skillgraph.bags.rosbag import BagWriter, read_bag
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError
from skillgraph.sacq.bag import read_trajectories
from skillgraph.views.video import read_overlay
from skillgraph.wire import qos as wire_qos
from skillgraph.wire import topics as tn
from skillgraph.wire.intentions import INTENTIONS
from skillgraph.wire.sacq import RecordError, make_label, parse_record, rewards_label

KINDS = {tn.SACQ_OBSERVATION: "observation", tn.SACQ_INTENTION: "intention", tn.SACQ_ACTION: "action",
         tn.SACQ_REWARDS: "rewards"}
DT = round(1e9 / 15)
OBS_DIM, XI = 4, 2


def _rclpy_records() -> dict[str, Any]:
    """One rclpy message of each kind, with values that exercise every field."""
    return {
        "observation": sacq_msgs.observation_to_msg(np.array([0.5, -1.25, 3.0, 1e-7], np.float32), 3, 4,
                                                    2_000_000_123, seed=100003),
        "intention": sacq_msgs.intention_to_msg(2, np.array([0.1, 0.2, 0.4, 0.2, 0.1]), 3, 4, 2_000_000_123),
        "action": sacq_msgs.action_to_msg(6, 0.7375, 4, 3, 4, 2_000_000_123),
        "rewards": sacq_msgs.rewards_to_msg(np.array([1.0, 0.5, 0.0, 0.0, 0.25]), 3, 4, False, True,
                                            2_000_000_123 + DT),
    }


@pytest.mark.parametrize("kind", ["observation", "intention", "action", "rewards"])
def test_a_typed_record_round_trips_rclpy_to_rosbags_with_the_same_values(kind: str) -> None:
    msg = _rclpy_records()[kind]
    topic = next(t for t, k in KINDS.items() if k == kind)
    typ = tn.TOPIC_TYPES[topic]
    assert typ == f"skillgraph_interfaces/msg/{type(msg).__name__}"
    theirs = typestore().deserialize_cdr(convert.to_cdr(msg), typ)
    assert not hasattr(theirs, "layout") and theirs.__msgtype__ == typ
    v_rclpy, d_rclpy = parse_record(msg, kind)
    v_bags, d_bags = parse_record(theirs, kind)
    assert v_rclpy == v_bags
    np.testing.assert_array_equal(d_rclpy, d_bags)
    assert d_bags.dtype == np.float64
    assert v_bags["episode"] == 3 and v_bags["step"] == 4
    assert v_bags["stamp_ns"] == 2_000_000_123 + (DT if kind == "rewards" else 0)
    expected = {
        "observation": ({"seed": 100003}, [0.5, -1.25, 3.0, np.float32(1e-7)]),
        "intention": ({"name": "lift", "seed": None}, [0.1, 0.2, 0.4, 0.2, 0.1]),
        "action": ({"intention": "stack", "seed": None}, [6.0, 0.7375]),
        "rewards": ({"intentions": ",".join(INTENTIONS), "terminated": False, "truncated": True},
                    [1.0, 0.5, 0.0, 0.0, 0.25]),
    }[kind]
    assert expected[0].items() <= v_bags.items()
    np.testing.assert_array_equal(d_bags, np.asarray(expected[1], np.float64))


def test_an_observation_of_an_unknown_seed_reads_as_none() -> None:
    msg = sacq_msgs.observation_to_msg(np.zeros(3), 0, 0, 0)
    assert msg.seed == -1
    assert parse_record(msg, "observation")[0]["seed"] is None


def _refused(msg: Any, kind: str, match: str, **kw: Any) -> None:
    with pytest.raises(RecordError, match=match):
        parse_record(msg, kind, **kw)


def test_malformed_typed_records_are_refused_with_what_and_where() -> None:
    recs = _rclpy_records()
    nan = recs["observation"]
    nan.state = [0.0, float("nan"), 0.0, 0.0]
    _refused(nan, "observation", r"observation record \(episode 3, step 4\) holds NaN/inf")
    _refused(recs["observation"], "observation", r"observation record \(episode 3, step 4\) carries 4 values, "
                                                 "expected 5", size=5)
    _refused(recs["rewards"], "rewards", "intentions must be reach,stack, got reach,move,lift,hover,stack",
             intentions=("reach", "stack"))
    short = _rclpy_records()["rewards"]
    short.rewards = [0.0, 1.0]
    _refused(short, "rewards", r"rewards record \(episode 3, step 4\) carries 2 rewards for 5 intentions")
    _refused(recs["action"], "observation", r"a SacqAction \(action record, episode 3, step 4\) where a "
                                            r"SacqObservation \(observation record\) was expected")
    _refused(recs["rewards"], "intention", "SacqRewards .* where a SacqIntention")
    bad_prob = _rclpy_records()["action"]
    bad_prob.probability = float("inf")
    _refused(bad_prob, "action", r"action record \(episode 3, step 4\) holds NaN/inf")
    seed = _rclpy_records()["observation"]
    seed.seed = -2
    _refused(seed, "observation", r"seed must be >= 0 \(or -1: not known\), got -2")
    before = _rclpy_records()["intention"]
    before.stamp.sec = -1
    _refused(before, "intention", "stamp sec=-1 nanosec=123 is no simulated time")
    overflow = _rclpy_records()["action"]
    overflow.stamp.nanosec = 2_000_000_000
    _refused(overflow, "action", "nanosec=2000000000 is no simulated time")
    unnamed = _rclpy_records()["intention"]
    unnamed.name = ""
    _refused(unnamed, "intention", "name .* must be non-empty")
    comma = _rclpy_records()["rewards"]
    comma.intentions = ["reach,move", "lift", "hover", "stack", "x"]
    _refused(comma, "rewards", "without ','", intentions=None)
    from std_msgs.msg import String

    _refused(String(data="hello"), "action", "a String is not a SAC-Q record")


def test_malformed_records_are_refused_in_rosbags_form_too() -> None:
    msg = _rclpy_records()["observation"]
    msg.state = [0.0, float("inf"), 0.0, 0.0]
    theirs = typestore().deserialize_cdr(convert.to_cdr(msg), tn.TOPIC_TYPES[tn.SACQ_OBSERVATION])
    _refused(theirs, "observation", r"episode 3, step 4\) holds NaN/inf")
    _refused(theirs, "rewards", "SacqObservation .* where a SacqRewards")


def test_the_builders_refuse_a_missing_stamp_and_values_the_types_cannot_hold() -> None:
    with pytest.raises(RecordError, match="stamp_ns .* is required, got None"):
        sacq_msgs.observation_to_msg(np.zeros(3), 0, 0, None)  # type: ignore[arg-type]
    with pytest.raises(RecordError, match="action record: stamp_ns"):
        sacq_msgs.action_to_msg(1, 0.5, 0, 0, 0, None)  # type: ignore[arg-type]
    with pytest.raises(convert.ConversionError, match="stamp_ns must be in"):
        sacq_msgs.intention_to_msg(0, np.ones(5) / 5, 0, 0, -1)
    with pytest.raises(RecordError, match="episode must be in"):
        sacq_msgs.rewards_to_msg(np.zeros(5), -1, 0, False, False, 0)
    with pytest.raises(RecordError, match="seed must be >= 0"):
        sacq_msgs.observation_to_msg(np.zeros(3), 0, 0, 0, seed=-1)
    with pytest.raises(RecordError, match="3 rewards for the 5 intentions"):
        sacq_msgs.rewards_to_msg(np.zeros(3), 0, 0, False, False, 0)


# --------------------------------------------------------------------------- one trajectory, two bags


def _trajectory(episodes: int = 2, steps: int = 3) -> list[dict[str, Any]]:
    """The records of ``episodes`` short episodes, as plain values (stamp = the sim time of the step)."""
    rng = np.random.default_rng(7)
    out, t = [], 0
    for ep in range(episodes):
        seed = 500 + ep
        for step in range(steps + 1):
            obs = rng.normal(size=OBS_DIM).astype(np.float32)
            out.append(dict(kind="observation", episode=ep, step=step, stamp=t, seed=seed, data=obs))
            if step == steps:
                break
            if step % XI == 0:
                probs = rng.dirichlet(np.ones(len(INTENTIONS)))
                out.append(dict(kind="intention", episode=ep, step=step, stamp=t, name=int(rng.integers(5)),
                                data=probs))
            out.append(dict(kind="action", episode=ep, step=step, stamp=t, intention=int(rng.integers(5)),
                            index=int(rng.integers(8)), prob=float(rng.uniform(0.05, 1.0))))
            t += DT
            out.append(dict(kind="rewards", episode=ep, step=step, stamp=t, terminated=False,
                            truncated=step == steps - 1, data=rng.normal(size=len(INTENTIONS))))
    return out


def _typed(r: dict[str, Any]) -> Any:
    """A rosbags typed record, built as a rclpy-free writer builds one."""
    types = typestore().types
    kind = r["kind"]
    cls = types[tn.TOPIC_TYPES[next(t for t, k in KINDS.items() if k == kind)]]
    common = dict(stamp=types["builtin_interfaces/msg/Time"](sec=r["stamp"] // 10**9, nanosec=r["stamp"] % 10**9),
                  episode=r["episode"], step=r["step"])
    if kind == "observation":
        return cls(**common, seed=r["seed"], state=np.asarray(r["data"], np.float64))
    if kind == "intention":
        return cls(**common, name=INTENTIONS[r["name"]], probabilities=np.asarray(r["data"], np.float64))
    if kind == "action":
        return cls(**common, intention=INTENTIONS[r["intention"]], index=r["index"], probability=r["prob"])
    return cls(**common, intentions=list(INTENTIONS), rewards=np.asarray(r["data"], np.float64),
               terminated=r["terminated"], truncated=r["truncated"])


def _legacy(r: dict[str, Any]) -> Any:
    """The same record as an older bag holds it: a Float64MultiArray with a make_label label."""
    types = typestore().types
    kind, ep, step, stamp = r["kind"], r["episode"], r["step"], r["stamp"]
    if kind == "observation":
        label, data = make_label(kind, stamp, seed=r["seed"], episode=ep, step=step), r["data"]
    elif kind == "intention":
        label, data = make_label(kind, stamp, name=INTENTIONS[r["name"]], episode=ep, step=step), r["data"]
    elif kind == "action":
        label = make_label(kind, stamp, intention=INTENTIONS[r["intention"]], episode=ep, step=step)
        data = [float(r["index"]), r["prob"]]
    else:
        label, data = rewards_label(ep, step, r["terminated"], r["truncated"], INTENTIONS, stamp), r["data"]
    values = np.asarray(data, np.float64).ravel()
    dim = types["std_msgs/msg/MultiArrayDimension"](label=label, size=values.size, stride=values.size)
    layout = types["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
    return types["std_msgs/msg/Float64MultiArray"](layout=layout, data=values)


def _write(path: Any, records: list[dict[str, Any]], legacy: bool) -> None:
    table = tn.LEGACY_TOPIC_TYPES if legacy else tn.TOPIC_TYPES
    with BagWriter(path) as bag:
        for topic in tn.SACQ_TOPICS:
            bag.add_topic(topic, table[topic], wire_qos.offered_qos(topic))
        for i, r in enumerate(records):
            topic = next(t for t, k in KINDS.items() if k == r["kind"])
            msg = _legacy(r) if legacy else _typed(r)
            bag.write(topic, r["stamp"] + i, typestore().serialize_cdr(msg, table[topic]))


@pytest.fixture(scope="module")
def two_bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Any]:
    root = tmp_path_factory.mktemp("sacq_bags")
    records = _trajectory()
    _write(root / "legacy", records, legacy=True)
    _write(root / "typed", records, legacy=False)
    return root / "legacy", root / "typed"


def test_a_legacy_bag_and_a_typed_bag_of_one_trajectory_give_the_same_episodes(two_bags: tuple[Any, Any]) -> None:
    legacy, typed = (read_trajectories(b) for b in two_bags)
    assert len(legacy.trajectories) == len(typed.trajectories) == 2
    assert legacy.intentions == typed.intentions == INTENTIONS
    assert legacy.dropped_partial == typed.dropped_partial == 0
    for a, b in zip(legacy.trajectories, typed.trajectories, strict=True):
        assert (a.episode, a.seed, a.stamp_ns, len(a)) == (b.episode, b.seed, b.stamp_ns, len(b)) != (0, None, None, 0)
        for field in ("obs", "actions", "behaviour_probs", "intentions", "rewards", "terminated", "truncated"):
            x, y = getattr(a, field), getattr(b, field)
            assert x.dtype == y.dtype and x.shape == y.shape, field
            np.testing.assert_array_equal(x, y, err_msg=field)
    assert [t.seed for t in typed.trajectories] == [500, 501] and typed.trajectories[1].stamp_ns == 3 * DT


def test_every_record_of_both_bags_parses_to_the_same_values(two_bags: tuple[Any, Any]) -> None:
    legacy, typed = (read_bag(b, list(tn.SACQ_TOPICS)) for b in two_bags)
    for topic, kind in KINDS.items():
        assert len(legacy[topic]) == len(typed[topic]) > 0
        for (_, a), (_, b) in zip(legacy[topic], typed[topic], strict=True):
            va, da = parse_record(a, kind)
            vb, db = parse_record(b, kind)
            assert va == vb
            np.testing.assert_array_equal(da, db)
    # The video's SAC-Q overlay reads either too.
    ol, ot = read_overlay(legacy), read_overlay(typed)
    assert (ol.stamps, ol.lines) == (ot.stamps, ot.lines) and len(ot.lines) == 4


def test_a_malformed_typed_record_in_a_bag_is_refused_naming_the_bag_and_message(tmp_path: Any) -> None:
    records = _trajectory(episodes=1)
    first_rewards = next(r for r in records if r["kind"] == "rewards")
    first_rewards["data"] = np.array([0.0, np.nan, 0.0, 0.0, 0.0])
    _write(tmp_path / "bad", records, legacy=False)
    with pytest.raises(BagError, match=r"/sacq/rewards message 0: rewards record \(episode 0, step 0\) holds NaN"):
        read_trajectories(tmp_path / "bad")
