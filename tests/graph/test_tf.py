"""Live TF and cameras the REP way, on one recorded graph run.

The sim bridge's ``/tf`` (moving joints, every control step) and ``/tf_static`` (fixed joints
and cameras, once, latched) equal, transform for transform, what ``skillgraph-bag tf``
computes from the same run's ``/joint_states`` (on a copy without the live ones: it refuses a
bag that holds them). Each image comes with a CameraInfo of its stamp and optical frame; the
optical frames are REP 103 links of the recorded URDF, whose meshes are ``package://`` URIs
the ament index resolves to installed files.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from msgs_py import convert
from msgs_py import topics as T
from ros_helpers import reserve_domain_id
from ros_nodes.launch import launcher
from sim_bridge.robot.description import CAMERAS, OPTICAL_RPY
from skillgraph.bags.rosbag import read_bag
from skillgraph_cli.bag import main as bag_main
from tf_helpers import copy_without, unresolved_mesh_uris

pytestmark = pytest.mark.slow  # separate node processes on DDS

REPO = Path(__file__).resolve().parents[2]
SKILLS_DIR = REPO / "policies" / "skills"
TASK, SEED = "A", 3
CAMERA_TOPICS = ((T.GRIPPER_IMAGE, T.GRIPPER_CAMERA_INFO), (T.STATIC_IMAGE, T.STATIC_CAMERA_INFO))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One recorded run (sim_bridge, executor, sequencer, recorder), both cameras on."""
    out = tmp_path_factory.mktemp("runs")
    with reserve_domain_id() as domain:
        res = launcher.run_task(TASK, SEED, record=True, skills_dir=str(SKILLS_DIR), out=out, domain_id=domain,
                                timeout_s=120, log=lambda *_: None)
    assert res.ok, (res.died, res.interrupted, res.run_dir)
    return res


def _published(run) -> dict[str, int]:
    m = re.search(r"published (\{.*\})", (run.run_dir / "logs" / "sim_bridge.log").read_text())
    assert m, "no publish counts in the sim bridge's log"
    return json.loads(m.group(1))


def _edges(tf) -> list[tuple[str, str, int, np.ndarray]]:
    return [(t.header.frame_id, t.child_frame_id, convert.ns_from_stamp(t.header.stamp),
             np.array([t.transform.translation.x, t.transform.translation.y, t.transform.translation.z,
                       t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w]))
            for t in tf.transforms]


def _assert_same(live, offline) -> None:
    a, b = _edges(live), _edges(offline)
    assert [e[:3] for e in a] == [e[:3] for e in b]
    for (*_, va), (*_, vb) in zip(a, b, strict=True):
        np.testing.assert_allclose(va, vb, rtol=0, atol=1e-9)


def test_live_tf_and_tf_static_equal_skillgraph_bag_tf_on_the_same_run(run, tmp_path):
    assert bag_main(["tf", str(run.bag), "--out", str(tmp_path / "refused")]) == 2  # holds /tf: refused
    without = copy_without(run.bag, tmp_path / "without_tf", {T.TF, T.TF_STATIC})
    assert bag_main(["tf", str(without), "--out", str(tmp_path / "offline")]) == 0
    live = read_bag(run.bag, [T.TF, T.TF_STATIC, T.JOINT_STATES])
    offline = read_bag(tmp_path / "offline", [T.TF, T.TF_STATIC])
    published = _published(run)
    assert len(live[T.TF]) == len(offline[T.TF]) == len(live[T.JOINT_STATES]) == published[T.TF] > 30
    for (_, a), (_, b), (_, js) in zip(live[T.TF], offline[T.TF], live[T.JOINT_STATES], strict=True):
        _assert_same(a, b)
        assert {e[2] for e in _edges(a)} == {convert.ns_from_stamp(js.header.stamp)}  # stamped as its joint state
    ((_, static_live),) = live[T.TF_STATIC]
    ((_, static_offline),) = offline[T.TF_STATIC]
    _assert_same(static_live, static_offline)
    assert published[T.TF_STATIC] == 1
    moving = {child for _, child, _, _ in _edges(live[T.TF][0][1])}
    fixed = {child for _, child, _, _ in _edges(static_live)}
    assert not moving & fixed and {c.optical_frame for c in CAMERAS} <= fixed
    assert {"panda_link1", "panda_leftfinger"} <= moving and {"panda_hand", "panda_grasptarget"} <= fixed


def test_each_image_comes_with_a_camera_info_of_its_stamp_and_optical_frame(run):
    msgs = read_bag(run.bag, [t for pair in CAMERA_TOPICS for t in pair])
    published = _published(run)
    for cam, (image_topic, info_topic) in zip(CAMERAS, CAMERA_TOPICS, strict=True):
        images, infos = msgs[image_topic], msgs[info_topic]
        assert images and published[image_topic] == published[info_topic]  # one info with each image
        by_stamp = {convert.ns_from_stamp(m.header.stamp): m for _, m in infos}
        fx, fy, cx, cy = cam.spec.pinhole()
        for _, image in images:
            info = by_stamp[convert.ns_from_stamp(image.header.stamp)]
            assert image.header.frame_id == info.header.frame_id == cam.optical_frame
            assert (info.width, info.height) == (image.width, image.height) == (cam.spec.width, cam.spec.height)
            assert info.k.tolist() == [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
            assert info.p.tolist() == [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
            assert info.distortion_model == "plumb_bob" and not info.d.any()
    gripper_images, gripper_infos = msgs[T.GRIPPER_IMAGE], msgs[T.GRIPPER_CAMERA_INFO]
    assert len(gripper_images) == len(gripper_infos) == published[T.GRIPPER_IMAGE]  # reliable: all recorded


def test_the_recorded_urdf_has_rep103_optical_frames_and_installed_package_meshes(run, tmp_path):
    ((_, desc),) = read_bag(run.bag, [T.ROBOT_DESCRIPTION])[T.ROBOT_DESCRIPTION]
    root = ET.fromstring(desc.data)
    links = {link.get("name") for link in root.iter("link")}
    joints = {j.find("child").get("link"): j for j in root.iter("joint")}
    for cam in CAMERAS:
        assert {cam.link, cam.optical_frame} <= links
        optical = joints[cam.optical_frame]
        assert optical.get("type") == "fixed" and optical.find("parent").get("link") == cam.link
        # REP 103: the optical frame (z forward, x right, y down) in its body link (x forward, z up).
        assert [float(v) for v in optical.find("origin").get("rpy").split()] == list(OPTICAL_RPY)
        assert joints[cam.link].find("parent").get("link") == cam.parent
    assert "file://" not in desc.data
    assert unresolved_mesh_uris(desc.data, tmp_path / "install") == []
