"""Topic names, their ROS 2 message types and frame ids of the wire contract, as plain strings.

This module is the single source of the topic strings and their type strings. It imports
nothing, so the ROS-free core (``skillgraph.bags``, the rollout writer) and the rclpy side
(``msgs_py.topics``, which re-exports these and adds the message classes) can both use it
without the core depending on rclpy.
"""

CLOCK = "/clock"
JOINT_STATES = "/joint_states"
EE_POSE = "/ee_pose"
GRIPPER_IMAGE = "/gripper_camera/image_raw"
STATIC_IMAGE = "/static_camera/image_raw"
# sensor_msgs/CameraInfo of each camera, one with each image (same stamp and frame id).
GRIPPER_CAMERA_INFO = "/gripper_camera/camera_info"
STATIC_CAMERA_INFO = "/static_camera/camera_info"
SCENE_JOINTS = "/scene/joint_states"
# sensor_msgs/JointState with names LIGHT_NAMES and positions 0.0 (off) / 1.0 (on).
SCENE_LIGHTS = "/scene/lights"
SKILL_ACTIVE = "/skill/active"
SKILL_STATUS = "/skill/status"
POSE_TARGET = "/skill/pose_target"
GRIPPER_COMMAND = "/gripper/command"
PARAM_DELTA = "/skill/param_delta"
# A skill the executor installed while running (its LoadSkill service), with its JSON: a bag
# says which version of each skill ran (the active skill's version is in /skill/status too).
SKILL_LOADED = "/skill/loaded"
# One per refiner decision: what an off-policy learner needs beside the observation and the
# delta (reward, terminated/truncated, skill, seeds, and the stamps of the observations the
# transition joins). See skillgraph.sacngmm.rollout_bag.
REFINER_TRANSITION = "/refiner/transition"
# Stamped with the control step the sequencer judged: the lockstep handshake (the executor
# computes step t's target once it has progress(t)).
SEQUENCER_PROGRESS = "/sequencer/progress"
# The task's per-skill result, latched, at the end of a run.
SEQUENCER_RESULT = "/sequencer/result"

# The SAC-Q scenes (stacking, assembly): state observation, the scheduler's intention, the
# action with its behaviour probability, and one reward per intention with the episode
# boundaries (skillgraph.wire.sacq).
SACQ_OBSERVATION = "/sacq/observation"
SACQ_INTENTION = "/sacq/intention"
SACQ_ACTION = "/sacq/action"
SACQ_REWARDS = "/sacq/rewards"
SACQ_TOPICS: tuple[str, ...] = (SACQ_OBSERVATION, SACQ_INTENTION, SACQ_ACTION, SACQ_REWARDS)

# std_msgs/String holding the Panda's URDF, latched (what robot_state_publisher publishes):
# with /joint_states what RViz and Foxglove draw the robot from (sim_bridge.robot.description).
ROBOT_DESCRIPTION = "/robot_description"
# tf2_msgs/TFMessage from the sim bridge (``skillgraph-bag tf`` computes the same offline): the
# URDF's moving joints every control step on TF, its fixed joints and the cameras once, latched,
# on TF_STATIC.
TF = "/tf"
TF_STATIC = "/tf_static"
# Per-topic counts from the recorder; never recorded itself, so not one of ALL_TOPICS (the
# topics of the graph's contract).
RECORDER_STATS = "/recorder/stats"

ALL_TOPICS: tuple[str, ...] = (
    CLOCK,
    JOINT_STATES,
    EE_POSE,
    GRIPPER_IMAGE,
    STATIC_IMAGE,
    SCENE_JOINTS,
    SCENE_LIGHTS,
    SKILL_ACTIVE,
    SKILL_STATUS,
    POSE_TARGET,
    GRIPPER_COMMAND,
    PARAM_DELTA,
    SKILL_LOADED,
    REFINER_TRANSITION,
    SEQUENCER_PROGRESS,
    SEQUENCER_RESULT,
    ROBOT_DESCRIPTION,
    TF,
    TF_STATIC,
    GRIPPER_CAMERA_INFO,
    STATIC_CAMERA_INFO,
    *SACQ_TOPICS,
)

# ROS 2 type string of each topic, in the "pkg/msg/Name" form rosbag2 and rosbags use.
TOPIC_TYPES: dict[str, str] = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    EE_POSE: "geometry_msgs/msg/PoseStamped",
    GRIPPER_IMAGE: "sensor_msgs/msg/Image",
    STATIC_IMAGE: "sensor_msgs/msg/Image",
    SCENE_JOINTS: "sensor_msgs/msg/JointState",
    SCENE_LIGHTS: "sensor_msgs/msg/JointState",
    SKILL_ACTIVE: "std_msgs/msg/String",
    SKILL_STATUS: "diagnostic_msgs/msg/DiagnosticStatus",
    POSE_TARGET: "geometry_msgs/msg/PoseStamped",
    GRIPPER_COMMAND: "std_msgs/msg/Float64",
    PARAM_DELTA: "skillgraph_interfaces/msg/ParamDelta",
    SKILL_LOADED: "skillgraph_interfaces/msg/SkillLoaded",
    REFINER_TRANSITION: "skillgraph_interfaces/msg/RefinerTransition",
    SEQUENCER_PROGRESS: "skillgraph_interfaces/msg/SequencerProgress",
    SEQUENCER_RESULT: "skillgraph_interfaces/msg/TaskResult",
    ROBOT_DESCRIPTION: "std_msgs/msg/String",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
    GRIPPER_CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    STATIC_CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    SACQ_OBSERVATION: "skillgraph_interfaces/msg/SacqObservation",
    SACQ_INTENTION: "skillgraph_interfaces/msg/SacqIntention",
    SACQ_ACTION: "skillgraph_interfaces/msg/SacqAction",
    SACQ_REWARDS: "skillgraph_interfaces/msg/SacqRewards",
}
# The recorder's statistics (published, never recorded).
RECORDER_STATS_TYPE = "skillgraph_interfaces/msg/RecorderStats"

# What these topics carried before the typed messages (labelled std_msgs/diagnostic_msgs
# layouts, JSON in String): bags recorded then still read (the readers take either).
LEGACY_TOPIC_TYPES: dict[str, str] = {
    PARAM_DELTA: "std_msgs/msg/Float64MultiArray",
    REFINER_TRANSITION: "diagnostic_msgs/msg/DiagnosticStatus",
    SEQUENCER_PROGRESS: "diagnostic_msgs/msg/DiagnosticArray",
    SEQUENCER_RESULT: "std_msgs/msg/String",
    **{t: "std_msgs/msg/Float64MultiArray" for t in SACQ_TOPICS},
}

# Joint names carried by SCENE_LIGHTS, in this order.
LIGHT_NAMES: tuple[str, ...] = ("lightbulb", "led")

# Frame ids: poses are in the robot base frame; camera images and CameraInfo carry their
# camera's REP 103 optical frame (z forward, x right, y down; links of the robot description).
BASE_FRAME = "panda_link0"
GRIPPER_CAMERA_FRAME = "gripper_camera_optical_frame"
STATIC_CAMERA_FRAME = "static_camera_optical_frame"
