"""Demonstration bags: what `skillgraph-demos` writes reads back without project code."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from ros_nodes.launch import demos as record_demos
from sim_bridge.tabletop.expert_rollout import WIDE_REGION, transition_episode
from sim_bridge.tabletop.transitions import TRANSITION_PAIRS
from skillgraph.bags.demo import read_demo
from skillgraph.skill_ids import SKILL_IDS, skill_info

REPO = Path(__file__).resolve().parents[2]
EXPECTED_TOPICS = set(record_demos.DEMO_TOPICS) | {"/gripper_camera/image_raw"}


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demos")
    rc = record_demos.main(["--skill", "D", "--skill", "B'", "--count", "2", "--seed", "40",
                            "--images", "--out", str(out)])
    assert rc == 0
    return out


def test_bag_layout_and_summary(demo_dir):
    bags = sorted(p.name for p in (demo_dir / "B_prime").iterdir())
    assert bags == ["B_prime_seed40", "B_prime_seed41"]
    for bag in (demo_dir / "D").iterdir():
        assert (bag / "metadata.yaml").is_file()
        assert len(list(bag.glob("*.mcap"))) == 1
    summary = json.loads((demo_dir / "summary.json").read_text())
    assert [s["skill"] for s in summary["skills"]] == ["D", "B'"]
    assert summary["versions"]["pybullet"]


def test_bag_reads_with_rosbags_alone(demo_dir):
    bag = demo_dir / "D" / "D_seed40"
    with AnyReader([bag]) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == EXPECTED_TOPICS
        counts = {t: c.msgcount for t, c in topics.items()}
        n = counts["/ee_pose"]
        assert n > 5
        assert all(counts[t] == n for t in EXPECTED_TOPICS - {"/skill/active"})
        assert counts["/skill/active"] == 1
        stamps = [s for c, s, _ in reader.messages(connections=[topics["/ee_pose"]])]
        poses = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=[topics["/ee_pose"]])]
    # Simulated time at 30 Hz, header stamps equal to log times.
    np.testing.assert_allclose(np.diff(stamps), 1e9 / 30, atol=1)
    assert stamps[0] == 0
    assert poses[3].header.stamp.sec * 10**9 + poses[3].header.stamp.nanosec == stamps[3]
    assert poses[0].header.frame_id == "panda_link0"


def test_bag_reads_with_the_mcap_reader(demo_dir):
    mcap_file = next((demo_dir / "B_prime" / "B_prime_seed40").glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        schemas = {s.name for s in reader.get_summary().schemas.values()}
        images = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/gripper_camera/image_raw"])]
    assert {"geometry_msgs/msg/PoseStamped", "sensor_msgs/msg/JointState", "sensor_msgs/msg/Image"} <= schemas
    assert images[0].encoding == "rgb8" and images[0].width == 64 and images[0].height == 64


def test_demo_content_matches_the_episode(demo_dir):
    demo = read_demo(demo_dir / "D" / "D_seed41")
    assert demo.custom["skill"] == "D" and demo.custom["seed"] == "41"
    assert demo.custom["success"] == "true"
    assert demo.images is not None and demo.images.shape[1:] == (64, 64, 3)
    # The LED is off at the start and on at the end: the scene, not the robot, says so.
    assert not demo.lights[0, 1] and demo.lights[-1, 1]
    np.testing.assert_allclose(np.linalg.norm(demo.ee_quat_xyzw, axis=1), 1.0, atol=1e-6)
    assert demo.joint_position.shape == (len(demo), 9)
    assert list(demo.scene_names) == ["drawer", "slider", "switch", "button"]


def test_existing_output_is_refused(demo_dir, capsys):
    rc = record_demos.main(["--skill", "D", "--count", "1", "--seed", "40", "--out", str(demo_dir)])
    assert rc == 2
    assert "exists" in capsys.readouterr().err
    # Nothing was lost: the earlier bags are still readable.
    assert read_demo(demo_dir / "D" / "D_seed40").custom["skill"] == "D"


def test_unknown_skill_and_bad_seed_are_clear_errors(tmp_path, capsys):
    assert record_demos.main(["--skill", "E", "--out", str(tmp_path / "x")]) == 2
    assert "unknown skill 'E'" in capsys.readouterr().err
    assert record_demos.main(["--skill", "A", "--seed", "-3", "--out", str(tmp_path / "y")]) == 2
    assert "--seed" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_check_mode_measures_without_writing(tmp_path, capsys):
    out = tmp_path / "none"
    assert record_demos.main(["--skill", "A", "--check", "2", "--out", str(out)]) == 0
    assert "2/2" in capsys.readouterr().out
    assert not out.exists()


def test_ssp_bags_keep_their_metadata(demo_dir):
    # The default start writes exactly the keys it always did (the shipped demos stay reproducible).
    custom = read_demo(demo_dir / "D" / "D_seed40").custom
    assert "start_kind" not in custom and json.loads(custom["ssp_region"])["center_m"] == [0.34, 0.0, 0.24]


@pytest.mark.slow  # records demonstrations
def test_transition_and_wide_demos_say_how_they_started(tmp_path):
    out = tmp_path / "demos"
    assert record_demos.main(["--skill", "D", "--starts", "transitions", "--prev", "A", "--prev", "B'",
                              "--count", "1", "--out", str(out)]) == 0
    assert record_demos.main(["--skill", "D", "--starts", "wide", "--count", "1", "--out", str(out)]) == 0
    seed_a = 40_000 + 100 * TRANSITION_PAIRS.index(("A", "D"))
    seed_b = 40_000 + 100 * TRANSITION_PAIRS.index(("B'", "D"))
    assert sorted(p.name for p in (out / "D").iterdir()) == \
        [f"D_after_A_seed{seed_a}", f"D_after_B_prime_seed{seed_b}", "D_wide_seed50000"]
    after_a = read_demo(out / "D" / f"D_after_A_seed{seed_a}")
    c = after_a.custom
    assert (c["start_kind"], c["prefix_skill"], c["seed"], c["success"]) == ("transitions", "A", str(seed_a), "true")
    assert int(c["prefix_steps"]) > 10 and "ssp_region" in c
    prefix_start = json.loads(c["prefix_start_scene"])
    start = json.loads(c["start_scene"])
    assert start["drawer"] - prefix_start["drawer"] >= 0.12  # D starts where A opened the drawer
    assert after_a.t_ns[0] == 0
    wide = read_demo(out / "D" / "D_wide_seed50000").custom
    assert wide["start_kind"] == "wide" and "ssp_region" not in wide
    assert json.loads(wide["start_region"])["half_extent_m"] == list(WIDE_REGION.half_extent_m)
    summary = json.loads((out / "summary_transitions.json").read_text())
    assert [(s["prev"], s["skill"]) for s in summary["skills"]] == [("A", "D"), ("B'", "D")]


def test_infeasible_transition_starts_are_skipped_and_reported(tmp_path, capsys, monkeypatch):
    # An expert X cut off after 3 steps fails: every start is infeasible, none is a failure of Y.
    monkeypatch.setattr(record_demos, "transition_episode", functools.partial(transition_episode, max_steps=3))
    out = tmp_path / "none"
    assert record_demos.main(["--skill", "B", "--starts", "transitions", "--prev", "C", "--count", "2",
                              "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "C > B" in printed and "2 (C failed after 3 steps)" in printed
    assert "infeasible starts: 2 of 2" in printed
    assert not (out / "B").exists()
    summary = json.loads((out / "summary_transitions.json").read_text())
    assert summary["skills"][0]["attempts"] == 0 and summary["skills"][0]["infeasible"] == {"C failed after 3 steps": 2}


def test_transition_check_prints_every_pair(capsys):
    assert record_demos.main(["--skill", "A'", "--starts", "transitions", "--prev", "A", "--check", "1"]) == 0
    printed = capsys.readouterr().out
    assert "A > A'" in printed and "1/1" in printed and "no bags written" in printed


@pytest.mark.slow  # every shipped bag decoded
@pytest.mark.parametrize("skill", SKILL_IDS)
def test_shipped_demonstrations_read_back(skill):
    folder = REPO / "recordings" / "demos" / skill_info(skill).slug
    bags = sorted(folder.glob("*_seed*"))
    assert len(bags) >= 5, f"expected shipped demonstrations in {folder}"
    for bag in bags:
        demo = read_demo(bag)
        assert demo.custom["skill"] == skill and demo.custom["success"] == "true"
        assert len(demo) >= 10


@pytest.mark.slow  # every shipped transition and wide-start bag decoded
@pytest.mark.parametrize("skill", SKILL_IDS)
def test_shipped_transition_demonstrations_read_back(skill):
    folder = REPO / "recordings" / "demos_transitions" / skill_info(skill).slug
    customs = [read_demo(bag).custom for bag in sorted(folder.glob("*_seed*"))]
    assert all(c["skill"] == skill and c["success"] == "true" for c in customs)
    prefixes = {c["prefix_skill"] for c in customs if c["start_kind"] == "transitions"}
    assert prefixes == set(SKILL_IDS) - {skill}, f"expected demos after every other skill in {folder}"
    assert sum(c["start_kind"] == "wide" for c in customs) >= 4
