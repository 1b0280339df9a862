"""Skills: fitting from the shipped demonstrations, refinement rule, skill files."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from skillgraph.bags.demo import read_demo
from skillgraph.errors import OutputExistsError
from skillgraph.sacngmm.fitting import find_demo_bags, fit_skill, training_data
from skillgraph.skills import manifold as mf
from skillgraph.skills.gmm import DegenerateDataError
from skillgraph.skills.refinement import (
    MAX_POS_DELTA_M,
    MAX_ROT_DELTA,
    N_FIELDS,
    DeltaError,
    RefinementSpace,
    labels,
)
from skillgraph.skills.skill_file import SkillFileError, is_close, load_skill, save_skill, skill_to_dict

REPO = Path(__file__).resolve().parents[2]
DEMOS = REPO / "recordings" / "demos"


@pytest.fixture(scope="module")
def skill_d():
    skill, _ = fit_skill(find_demo_bags(DEMOS / "D"))
    return skill


@pytest.mark.slow  # fits a skill from the shipped demonstrations
def test_fit_records_provenance(skill_d):
    meta = skill_d.metadata
    assert skill_d.skill_id == "D" and skill_d.n_components == 4
    assert meta["fit"]["seed"] == 0 and meta["fit"]["converged"]
    assert len(meta["demos"]) == 8 and all(len(d["sha256"]) == 64 for d in meta["demos"])
    assert all(not d["path"].startswith("/") for d in meta["demos"])
    np.testing.assert_allclose(skill_d.gmm.priors.sum(), 1.0)


def test_skill_step_heads_to_the_goal(skill_d):
    start = skill_d.goal + np.array([-0.05, 0.10, 0.15])
    target, quat = skill_d.step(start)
    assert np.linalg.norm(target - skill_d.goal) < np.linalg.norm(start - skill_d.goal)
    assert abs(np.linalg.norm(quat) - 1.0) < 1e-9
    batch_t, batch_q = skill_d.step_batch(np.stack([start, start]))
    np.testing.assert_allclose(batch_t[0], target, atol=1e-12)


def test_zero_delta_changes_nothing(skill_d):
    space = RefinementSpace(skill_d)
    refined = space.apply(space.zero()).skill
    assert is_close(refined, skill_d, tol=1e-12)
    assert space.size == 4 * N_FIELDS and len(space.labels) == space.size
    assert labels(1) == ["k0/in_x", "k0/in_y", "k0/in_z", "k0/out_x", "k0/out_y", "k0/out_z",
                         "k0/rot_x", "k0/rot_y", "k0/rot_z", "k0/prior"]


def test_deltas_are_bounded_and_non_cumulative(skill_d):
    space = RefinementSpace(skill_d)
    d = space.zero().reshape(4, N_FIELDS)
    d[1, 0] = 0.03
    d[2, 6:9] = [0.05, 0.0, 0.0]
    d[3, 9] = 0.5
    first = space.apply(d.ravel()).skill
    second = space.apply(d.ravel()).skill  # the same delta again: the same skill, not twice the change
    assert is_close(first, second)
    np.testing.assert_allclose(first.gmm.means_e[1, 0] - skill_d.gmm.means_e[1, 0], 0.03)
    assert abs(mf.distance(first.gmm.means_q[2], skill_d.gmm.means_q[2]) - 0.05) < 1e-9
    assert first.gmm.priors[3] > skill_d.gmm.priors[3] and abs(first.gmm.priors.sum() - 1) < 1e-12
    # The original skill object is untouched.
    assert is_close(space.original, skill_d)
    # Out of bounds: refused, or clipped onto the bounds when asked.
    d[0, 4] = 0.2
    with pytest.raises(DeltaError, match="k0/out_y"):
        space.apply(d.ravel())
    clipped = space.apply(d.ravel(), clip=True)
    assert clipped.clipped and clipped.delta[0, 4] == MAX_POS_DELTA_M
    d[0, 4] = 0.0
    d[2, 6:9] = [1.0, 1.0, 0.0]
    with pytest.raises(DeltaError, match="rot norm"):
        space.apply(d.ravel())
    assert abs(np.linalg.norm(space.apply(d.ravel(), clip=True).delta[2, 6:9]) - MAX_ROT_DELTA) < 1e-12
    # Any action in [-1, 1] maps inside the bounds.
    assert not space.check(space.from_action(np.ones(space.size)))[1]


def test_bad_deltas_are_refused_and_the_skill_survives(skill_d):
    space = RefinementSpace(skill_d)
    for bad, match in ((np.zeros(7), "shape"), (np.full(space.size, np.nan), "nan"),
                       (np.r_[np.zeros(space.size - 1), np.inf], "inf")):
        with pytest.raises(DeltaError, match=match):
            space.apply(bad)
    assert is_close(space.apply(space.zero()).skill, skill_d)


def test_skill_file_round_trip(skill_d, tmp_path):
    path = save_skill(skill_d, tmp_path / "D.json")
    loaded = load_skill(path)
    assert is_close(loaded, skill_d, tol=0.0)
    assert loaded.metadata == json.loads(json.dumps(skill_d.metadata))
    with pytest.raises(OutputExistsError):
        save_skill(skill_d, path)
    save_skill(skill_d, path, overwrite=True)


def _tampered(skill, tmp_path, edit, name="bad.json") -> Path:
    doc = skill_to_dict(skill)
    edit(doc)
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.pop("priors"), "priors"),
    (lambda d: d.__setitem__("priors", [0.5, 0.5, 0.5, 0.5]), "priors"),
    (lambda d: d["means"][1].__setitem__(9, 2.0), "means"),
    (lambda d: d.__setitem__("covariances", (-np.eye(9)[None].repeat(4, 0)).tolist()), "covariances"),
    (lambda d: d["covariances"][0][0].__setitem__(1, 5.0), "covariances"),
    (lambda d: d.__setitem__("goal", [0.0, 1.0]), "goal"),
    (lambda d: d.__setitem__("skill_id", "Q"), "skill_id"),
    (lambda d: d.__setitem__("version", 99), "version"),
    (lambda d: d.__setitem__("n_components", 3), "priors"),
    # Values that load and then fail silently (GMR divides by ~0) or kill the executor at step 1.
    (lambda d: d.__setitem__("covariances", (1e-300 * np.eye(9)[None].repeat(4, 0)).tolist()), "covariances"),
    (lambda d: d.__setitem__("covariances", (1e300 * np.eye(9)[None].repeat(4, 0)).tolist()), "covariances"),
    (lambda d: d.__setitem__("goal", [1e308, 0.0, 0.0]), "goal"),
    (lambda d: d["means"][0].__setitem__(0, 50.0), "means"),
])
def test_tampered_skill_files_name_the_file_and_field(skill_d, tmp_path, edit, field):
    p = _tampered(skill_d, tmp_path, edit)
    with pytest.raises(SkillFileError) as info:
        load_skill(p)
    assert str(p) in str(info.value) and field in str(info.value)


def test_corrupt_skill_files(tmp_path):
    p = tmp_path / "garbage.json"
    p.write_text("{not json")
    with pytest.raises(SkillFileError, match="garbage.json.*not valid JSON"):
        load_skill(p)
    p.write_text('{"priors": NaN}')
    with pytest.raises(SkillFileError, match="NaN"):
        load_skill(p)
    with pytest.raises(SkillFileError, match="does not exist"):
        load_skill(tmp_path / "missing.json")


def test_a_skill_file_loaded_under_another_skills_name_is_refused(tmp_path):
    import shutil

    from skillgraph.skills.skill_file import load_skills

    shipped = Path(__file__).resolve().parents[2] / "policies" / "skills"
    folder = tmp_path / "skills"
    shutil.copytree(shipped, folder)
    shutil.copy(folder / "B.json", folder / "A.json")  # B's model would run as A
    with pytest.raises(SkillFileError, match=r"A\.json: field 'skill_id' is 'B', but the file is loaded as skill 'A'"):
        load_skills(folder)


def test_deeply_nested_json_is_a_clear_error(tmp_path):
    p = tmp_path / "deep.json"
    p.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(SkillFileError, match="deep.json: JSON nested too deeply"):
        load_skill(p)


def test_degenerate_demonstrations_are_refused():
    demos = [read_demo(b) for b in find_demo_bags(DEMOS / "A")[:3]]
    with pytest.raises(DegenerateDataError, match="at least 2"):
        training_data(demos[:1])
    frozen = [type(d)(**{**d.__dict__, "ee_position": np.repeat(d.ee_position[:1], len(d), 0)}) for d in demos]
    with pytest.raises(DegenerateDataError, match="constant"):
        training_data(frozen)
    nan = [type(d)(**{**d.__dict__, "ee_position": d.ee_position * np.nan}) for d in demos]
    with pytest.raises(DegenerateDataError, match="NaN"):
        training_data(nan)


def test_fit_refuses_a_demo_folder_holding_an_interrupted_recording(tmp_path):
    import shutil

    from skillgraph.errors import BagError

    folder = tmp_path / "D"
    shutil.copytree(DEMOS / "D", folder)
    victim = sorted(folder.iterdir())[0]
    (victim / "metadata.yaml").unlink()  # what a killed recorder leaves
    with pytest.raises(BagError, match=f"{victim.name} hold MCAP files but no metadata.yaml"):
        find_demo_bags(folder)


def _graph_bag(path: Path, parts: list) -> Path:
    """A graph run's bag: the samples of each (skill, demo) of ``parts`` in turn, with
    ``/skill/active`` switching to that skill just before its first sample ("" at the end)."""
    from msgs_py import convert, qos
    from msgs_py import topics as T
    from skillgraph.bags.rosbag import BagWriter

    topics = (T.EE_POSE, T.JOINT_STATES, T.SCENE_JOINTS, T.SCENE_LIGHTS, T.GRIPPER_COMMAND, T.POSE_TARGET,
              T.SKILL_ACTIVE)
    t = 0
    with BagWriter(path) as bag:
        for topic in topics:
            bag.add_topic(topic, T.TOPIC_TYPES[topic], offered_qos=qos.offered_qos(topic))
        for skill, d in parts:
            bag.write(T.SKILL_ACTIVE, t + 1, convert.to_cdr(convert.string_to_msg(skill)))
            for i in range(len(d)):
                t += 33_333_333
                msgs = {T.EE_POSE: convert.pose_to_msg(d.ee_position[i], d.ee_quat_xyzw[i], t),
                        T.JOINT_STATES: convert.joint_state_to_msg(d.joint_names, d.joint_position[i], stamp_ns=t),
                        T.SCENE_JOINTS: convert.joint_state_to_msg(d.scene_names, d.scene_position[i], stamp_ns=t),
                        T.SCENE_LIGHTS: convert.lights_to_msg(*d.lights[i], t),
                        T.GRIPPER_COMMAND: convert.float64_to_msg(d.gripper_command[i]),
                        T.POSE_TARGET: convert.pose_to_msg(d.target_position[i], d.target_quat_xyzw[i], t)}
                for topic, msg in msgs.items():
                    bag.write(topic, t, convert.to_cdr(msg))
        bag.write(T.SKILL_ACTIVE, t + 1, convert.to_cdr(convert.string_to_msg("")))  # the task is done
    return path


def test_a_graph_runs_bag_is_fitted_by_the_stretches_of_the_skill_asked_for(tmp_path, capsys):
    from skillgraph_cli.fit import main as fit_main

    a_bags, b_bags = find_demo_bags(DEMOS / "A")[:2], find_demo_bags(DEMOS / "B")[:2]
    runs = tmp_path / "runs"
    runs.mkdir()
    graph = [_graph_bag(runs / f"run{i}", [("A", read_demo(a)), ("B", read_demo(b))])
             for i, (a, b) in enumerate(zip(a_bags, b_bags, strict=True))]
    assert read_demo(graph[0]).skills_run() == ["A", "B"]
    fit = dict(n_components=2, init="kmeans", max_iter=30)
    from_graph, _ = fit_skill(graph, "A", **fit)
    from_demos, _ = fit_skill(a_bags, "A", **fit)
    assert is_close(from_graph, from_demos, tol=1e-9)  # the same samples: A's stretches, nothing of B
    assert [d["segments"] for d in from_graph.metadata["demos"]] == [[[0, len(read_demo(a))]] for a in a_bags]
    # without a skill, or with one the runs did not run: refused, naming the bag and its skills
    with pytest.raises(DegenerateDataError, match=r"run0 is a run of several skills \(A, B on /skill/active\)"):
        fit_skill(graph, **fit)
    with pytest.raises(DegenerateDataError, match=r"another skill than C: .*run0 \(A, B\)"):
        fit_skill(graph, "C", **fit)
    assert fit_main(["--demos", str(runs), "--out", str(tmp_path / "A.json"), "--k", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run0 is a run of several skills (A, B" in err and "--skill" in err, err
    assert fit_main(["--demos", str(runs), "--skill", "A", "--out", str(tmp_path / "A.json"), "--k", "2"]) == 0
    assert capsys.readouterr().out.startswith("A     2 demos")


def _held_first(d, n: int):
    """``d`` with ``n`` samples before it in which the target is held at the first pose (nothing commanded)."""
    per_sample = {f: getattr(d, f) for f in ("t_ns", "ee_position", "ee_quat_xyzw", "joint_position", "scene_position",
                                              "lights", "gripper_command")}
    held = {f: np.concatenate([np.repeat(v[:1], n, axis=0), v]) for f, v in per_sample.items()}
    held["target_position"] = np.concatenate([np.repeat(d.ee_position[:1], n, axis=0), d.target_position])
    held["target_quat_xyzw"] = np.concatenate([np.repeat(d.ee_quat_xyzw[:1], n, axis=0), d.target_quat_xyzw])
    return replace(d, images=None, **held)


def test_a_stretch_is_fitted_from_its_first_commanded_move(tmp_path):
    """A person starts a moment after the skill does: the held samples before are left out."""
    a_bags = find_demo_bags(DEMOS / "A")[:2]
    graph = [_graph_bag(tmp_path / f"run{i}", [("A", _held_first(read_demo(a), 5))]) for i, a in enumerate(a_bags)]
    fit = dict(n_components=2, init="kmeans", max_iter=30)
    from_graph, _ = fit_skill(graph, "A", **fit)
    from_demos, _ = fit_skill(a_bags, "A", **fit)
    assert is_close(from_graph, from_demos, tol=1e-9)
    assert [d["segments"] for d in from_graph.metadata["demos"]] == [[[5, 5 + len(read_demo(a))]] for a in a_bags]
