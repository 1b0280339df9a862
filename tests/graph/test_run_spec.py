"""The launcher's run specs (``RunSpec``, ``StackRunSpec``): every choice is checked when a spec is
made, before a run folder or a node exists, and a spec gives the graph ``run_task`` starts. No node
process is started here."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from ros_nodes.launch.launcher import LaunchError, RunSpec, StackRunSpec, run_task


@pytest.mark.parametrize("choices, msg", [
    ({"recorder": {"include": ["("]}, "record": True}, "is not a regular expression"),
    ({"foxglove_port": 70000}, "a TCP port is 0-65535"),
    ({"recorder": {"max_duration_s": 1.0}}, "recorder options need --record"),
    ({"recorder": {"colour": "red"}, "record": True}, "unknown recorder option"),
    ({"only": ["simbridge"], "join_domain": 42}, "--nodes: simbridge not in this run's graph"),
    ({"mode": "fast"}, "mode must be lockstep or free"),
    ({"policy": "greedy"}, "unknown policy"),
    ({"record": True, "external_recorder": True}, "give one of them"),
    ({"entry": "sometimes"}, "entry must be one of auto, always, never"),
])
def test_a_bad_choice_is_refused_before_a_run_folder_is_made(choices, msg, tmp_path):
    with pytest.raises(LaunchError, match=msg):
        RunSpec(out=tmp_path, images=False, **choices)
    with pytest.raises(LaunchError, match=msg):
        run_task("D", out=tmp_path, images=False, log=lambda *a: None, **choices)
    assert not any(tmp_path.iterdir())


def test_a_spec_gives_the_graph_of_its_choices(tmp_path):
    spec = RunSpec(task="DA", seed=3, refiner="zero", record=True, sim_time=True, foxglove_port=8765,
                   recorder={"include": ["/ee_pose"]})
    assert spec.node_names() == ["sim_bridge", "skill_executor", "sequencer", "skill_refiner", "foxglove", "recorder"]
    nodes = spec.nodes(tmp_path)
    assert list(nodes) == spec.node_names()
    assert all(params["use_sim_time"] is True for params in nodes.values())
    assert nodes["sim_bridge"]["image_every"] == 1 and nodes["sim_bridge"]["recorder_include"] == "['/ee_pose']"
    # the recorder records /ee_pose only: it is among the pose readers, not among the progress readers
    assert nodes["sim_bridge"]["wait_for_nodes"] == "['skill_executor', 'sequencer', 'skill_refiner', 'recorder']"
    assert nodes["sequencer"]["expected_nodes"] == "['skill_executor', 'skill_refiner']"
    assert nodes["sequencer"]["result_path"] == str(tmp_path / "result.json")
    assert nodes["recorder"]["output"] == str(tmp_path / "bag")
    assert spec.what == "task DA (D -> A)"
    assert dataclasses.replace(spec) == spec  # checking again changes nothing
    # Without entry moves the sequencer reads no pose, and the sim does not wait for it to.
    plain = dataclasses.replace(spec, entry="never").nodes(tmp_path)
    assert plain["sim_bridge"]["wait_for_nodes"] == "['skill_executor', 'skill_refiner', 'recorder']"
    assert plain["sequencer"]["entry"] == plain["skill_executor"]["entry"] == "never"


def test_a_spec_without_images_and_refiner_renders_nothing(tmp_path):
    nodes = RunSpec(task="D", images=False, mode="free").nodes(tmp_path)
    assert list(nodes) == ["sim_bridge", "skill_executor", "sequencer"]
    assert nodes["sim_bridge"]["image_every"] == 0 and nodes["sim_bridge"]["static_every"] == 0
    assert nodes["skill_executor"]["lockstep"] is False


def test_a_stack_spec_is_checked_and_gives_its_graph(tmp_path):
    with pytest.raises(LaunchError, match="episodes must be >= 1"):
        StackRunSpec(episodes=0, policy="expert")
    with pytest.raises(LaunchError, match="needs a trained SAC-Q agent"):
        StackRunSpec(checkpoint=tmp_path / "none")
    spec = StackRunSpec(episodes=2, scene="assembly", policy="expert", epsilon=0.3, order="reverse", record=True)
    nodes = spec.nodes(tmp_path)
    assert list(nodes) == ["assembly_bridge", "sacq_scheduler", "sacq_actor", "recorder"]
    assert nodes["assembly_bridge"]["wait_for_subscribers"] == 3
    assert nodes["sacq_actor"] == {"policy": "expert", "epsilon": 0.3, "xi": 40, "seed": 0, "scene": "assembly",
                                   "order": "reverse"}
    assert spec.what == "2 assembly episodes"
    assert not Path(tmp_path / "none").exists()
