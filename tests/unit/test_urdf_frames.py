"""The robot description's frames, ROS-side-free: the moving/fixed split, the cameras' REP 103
optical frames where the sim renders from (view matrices and a rendered point), their pinhole
intrinsics, and ``skillgraph-bag tf``'s ``/tf`` + ``/tf_static`` on a small bag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability

from sim_bridge.robot import cameras
from sim_bridge.robot.description import CAMERAS, MESH_URI, mesh_source, mesh_uris, package_file, panda_urdf
from sim_bridge.robot.panda import JOINT_NAMES
from skillgraph.bags.rosbag import BagWriter, read_bag
from skillgraph.bags.tf import UrdfKinematics, add_tf
from skillgraph.bags.typestore import typestore
from skillgraph.errors import BagError
from skillgraph.wire import topics as tn
from skillgraph.wire.qos import offered_qos
from skillgraph.wire.topics import BASE_FRAME, GRIPPER_CAMERA_FRAME, STATIC_CAMERA_FRAME

FIXED_CHILDREN = {"panda_link8", "panda_hand", "panda_grasptarget", "gripper_camera_link", GRIPPER_CAMERA_FRAME,
                  "static_camera_link", STATIC_CAMERA_FRAME}


def _matrix(translation, quat_xyzw) -> np.ndarray:
    x, y, z, w = quat_xyzw
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = translation
    return m


def _in_base(kin: UrdfKinematics, frame: str, q=None) -> np.ndarray:
    """The pose (4x4) of ``frame`` in panda_link0, chained through the URDF's transforms."""
    edges = {t.child: t for t in kin.transforms(JOINT_NAMES, np.zeros(9) if q is None else q)}
    pose = np.eye(4)
    while frame != BASE_FRAME:
        t = edges[frame]
        pose = _matrix(t.translation, t.rotation_xyzw) @ pose
        frame = t.parent
    return pose


def _view_of(optical: np.ndarray) -> np.ndarray:
    """The OpenGL view matrix (world -> camera, y up, z backwards) of an optical frame's pose."""
    return np.linalg.inv(optical @ np.diag([1.0, -1.0, -1.0, 1.0]))


@pytest.fixture(scope="module")
def kin() -> UrdfKinematics:
    return UrdfKinematics(panda_urdf())


def test_the_urdf_splits_its_joints_into_moving_and_fixed(kin) -> None:
    assert [j.name for j in kin.moving] == list(JOINT_NAMES)  # what /joint_states carries: all of /tf
    assert {t.child for t in kin.static_transforms()} == FIXED_CHILDREN
    moving = kin.moving_transforms(JOINT_NAMES, np.linspace(0.1, 0.9, 9))
    assert [(t.parent, t.child) for t in moving] == [(j.parent, j.child) for j in kin.moving]
    # transforms() is both, in URDF order; a joint not named keeps its last value.
    assert {t.child for t in kin.transforms([], [])} == FIXED_CHILDREN | {j.child for j in kin.moving}
    assert kin.moving_transforms(["panda_joint1"], [np.nan]) == moving


def test_the_kinematics_is_pybullets(world, kin) -> None:
    world.reset(np.array([0.45, 0.1, 0.25]))
    q, _, _ = world.joint_state()
    pos, quat = world.robot.hand_pose()
    np.testing.assert_allclose(_in_base(kin, "panda_hand", q), _matrix(pos, quat), atol=1e-6)


def test_each_camera_is_a_rep103_optical_frame_under_its_link(kin) -> None:
    static = {t.child: t for t in kin.static_transforms()}
    for cam in CAMERAS:
        assert static[cam.link].parent == cam.parent and static[cam.optical_frame].parent == cam.link
        t = static[cam.optical_frame]
        r = _matrix(t.translation, t.rotation_xyzw)[:3, :3]  # the optical axes in the camera link
        np.testing.assert_allclose(r[:, 2], [1, 0, 0], atol=1e-12)  # z forward = the link's x
        np.testing.assert_allclose(r[:, 0], [0, -1, 0], atol=1e-12)  # x right = -y (left)
        np.testing.assert_allclose(r[:, 1], [0, 0, -1], atol=1e-12)  # y down = -z (up)
    assert {c.optical_frame for c in CAMERAS} == {GRIPPER_CAMERA_FRAME, STATIC_CAMERA_FRAME}


def test_the_optical_frames_are_where_the_sim_renders_from(world, kin) -> None:
    world.reset(np.array([0.5, -0.05, 0.3]))
    q, _, _ = world.joint_state()
    p = world._p  # the physics client: the views are computed as the world renders them
    gripper = _in_base(kin, GRIPPER_CAMERA_FRAME, q)
    view = np.array(cameras.gripper_view(p, *world.robot.hand_pose())).reshape(4, 4).T
    np.testing.assert_allclose(_view_of(gripper), view, atol=1e-6)
    static = _in_base(kin, STATIC_CAMERA_FRAME, q)
    np.testing.assert_allclose(_view_of(static), np.array(cameras.static_view(p)).reshape(4, 4).T, atol=1e-6)
    assert static[2, 1] < -0.5  # the image's down is the world's down, mostly


def _red_centroid(rgb: np.ndarray) -> np.ndarray:
    mask = (rgb[:, :, 0] > 150) & (rgb[:, :, 1] < 80) & (rgb[:, :, 2] < 80)
    ys, xs = np.nonzero(mask)
    assert xs.size >= 4, "the sphere is not in the image"
    return np.array([xs.mean(), ys.mean()])


@pytest.mark.parametrize("camera", [GRIPPER_CAMERA_FRAME, STATIC_CAMERA_FRAME])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.03, -0.02), (-0.04, 0.03)])
def test_a_point_renders_where_the_optical_frame_and_the_intrinsics_project_it(kin, camera, offset) -> None:
    """Pixel (u, v) = K (x/z, y/z) of the point in the optical frame, as image_geometry projects it
    (on the axis: the principal point, to a tenth of a pixel)."""
    import pybullet
    from pybullet_utils import bullet_client

    cam = next(c for c in CAMERAS if c.optical_frame == camera)
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        hand_pos, hand_quat = np.array([0.4, 0.1, 0.5]), np.array([1.0, 0.0, 0.0, 0.0])
        if camera == GRIPPER_CAMERA_FRAME:
            static = {t.child: t for t in kin.static_transforms()}
            optical = (_matrix(hand_pos, hand_quat) @ _matrix(static[cam.link].translation,
                                                              static[cam.link].rotation_xyzw)
                       @ _matrix(static[camera].translation, static[camera].rotation_xyzw))
            view = cameras.gripper_view(client, hand_pos, hand_quat)
        else:
            optical, view = _in_base(kin, camera), cameras.static_view(client)
        scale = 1.0 if camera == GRIPPER_CAMERA_FRAME else 5.0
        point = optical @ np.array([offset[0] * scale, offset[1] * scale, 0.25 * scale, 1.0])
        shape = client.createVisualShape(client.GEOM_SPHERE, radius=0.015 if camera == GRIPPER_CAMERA_FRAME else 0.02,
                                         rgbaColor=[1, 0, 0, 1])
        client.createMultiBody(baseVisualShapeIndex=shape, basePosition=point[:3].tolist())
        rgb = cameras.render(client, cam.spec, view)
    finally:
        client.disconnect()
    fx, fy, cx, cy = cam.spec.pinhole()
    x, y, z, _ = np.linalg.inv(optical) @ point
    np.testing.assert_allclose(_red_centroid(rgb), [fx * x / z + cx, fy * y / z + cy],
                               atol=0.1 if offset == (0.0, 0.0) else 0.4)  # off the axis: a few pixels' blob


def test_the_pinhole_intrinsics_follow_the_vertical_field_of_view() -> None:
    fx, fy, cx, cy = cameras.TABLETOP_STATIC_CAMERA.pinhole()
    assert fx == fy and (cx, cy) == (160.0, 119.0)
    assert np.isclose(2 * np.degrees(np.arctan(120 / fy)), cameras.TABLETOP_STATIC_CAMERA.fov_deg)


def test_meshes_are_package_uris_of_files_the_sim_loads() -> None:
    uris = mesh_uris(panda_urdf())
    assert uris and all(u.startswith(MESH_URI) for u in uris) and "file://" not in panda_urdf()
    assert all(mesh_source(u) is not None for u in uris)
    for bad in ("package://skillgraph/meshes/panda/../panda.urdf", "package://other/x.obj", MESH_URI + "visual/x"):
        assert mesh_source(bad) is None


# --------------------------------------------------------------------------- skillgraph-bag tf


def _bag(path: Path, n: int, extra: str | None = None) -> Path:
    store = typestore()
    String, JointState = store.types["std_msgs/msg/String"], store.types["sensor_msgs/msg/JointState"]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    with BagWriter(path) as w:
        for topic in (tn.ROBOT_DESCRIPTION, tn.JOINT_STATES, *([extra] if extra else [])):
            w.add_topic(topic, tn.TOPIC_TYPES[topic], offered_qos(topic))
        w.write(tn.ROBOT_DESCRIPTION, 1, store.serialize_cdr(String(data=panda_urdf()), "std_msgs/msg/String"))
        for i in range(n):
            js = JointState(header=Header(stamp=Time(sec=i, nanosec=5), frame_id=""), name=list(JOINT_NAMES),
                            position=np.full(9, 0.01 * i), velocity=np.zeros(0), effort=np.zeros(0))
            w.write(tn.JOINT_STATES, 10 + i, store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
    return path


def test_bag_tf_puts_moving_joints_on_tf_and_fixed_ones_once_on_tf_static(tmp_path: Path, kin) -> None:
    assert add_tf(_bag(tmp_path / "in", 3), tmp_path / "out") == 3
    msgs = read_bag(tmp_path / "out", [tn.TF, tn.TF_STATIC])
    assert [log for log, _ in msgs[tn.TF]] == [10, 11, 12]
    ((log, static),) = msgs[tn.TF_STATIC]
    assert log == 10 and {t.child_frame_id for t in static.transforms} == FIXED_CHILDREN
    assert (static.transforms[0].header.stamp.sec, static.transforms[0].header.stamp.nanosec) == (0, 5)
    for i, (_, tf) in enumerate(msgs[tn.TF]):
        assert [t.child_frame_id for t in tf.transforms] == [j.child for j in kin.moving]
        assert {(t.header.stamp.sec, t.header.stamp.nanosec) for t in tf.transforms} == {(i, 5)}
    with AnyReader([tmp_path / "out"]) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert qos[tn.TF_STATIC].durability == QosDurability.TRANSIENT_LOCAL  # latched, as live
    assert qos[tn.TF].durability == QosDurability.VOLATILE


@pytest.mark.parametrize("topic", [tn.TF, tn.TF_STATIC])
def test_bag_tf_refuses_a_bag_that_holds_tf_already(tmp_path: Path, topic: str) -> None:
    with pytest.raises(BagError, match=f"already has {topic}"):
        add_tf(_bag(tmp_path / "in", 1, extra=topic), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_package_uris_resolve_through_the_ament_index_first(tmp_path: Path, monkeypatch) -> None:
    uri = MESH_URI + "visual/link1.obj"
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert package_file(uri) == mesh_source(uri)  # no install: where the install takes it from
    prefix = tmp_path / "install"
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages/skillgraph").touch()
    installed = prefix / "share/skillgraph/meshes/panda/visual/link1.obj"
    installed.parent.mkdir(parents=True)
    installed.write_bytes(b"v")
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'elsewhere'}:{prefix}")
    assert package_file(uri) == installed
    assert package_file(MESH_URI + "visual/link2.obj") is None  # that install lacks it
    for bad in ("package://skillgraph/meshes/../../../etc/passwd", "package://skillgraph//etc/passwd", "file:///etc"):
        assert package_file(bad) is None
