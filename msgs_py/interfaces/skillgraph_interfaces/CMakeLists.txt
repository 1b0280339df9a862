cmake_minimum_required(VERSION 3.16)
project(skillgraph_interfaces)

# Built by ../build.py from the ros-jazzy-* wheels (no system ROS).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ParamDelta.msg"
  "msg/RecordedTopic.msg"
  "msg/RecorderStats.msg"
  "msg/RefinerTransition.msg"
  "msg/SacqAction.msg"
  "msg/SacqIntention.msg"
  "msg/SacqObservation.msg"
  "msg/SacqRewards.msg"
  "msg/SequencerProgress.msg"
  "msg/SkillLoaded.msg"
  "msg/SkillOutcome.msg"
  "msg/TaskResult.msg"
  "action/ExecuteTask.action"
  "srv/LoadSkill.srv"
  "srv/ListSkills.srv"
  "srv/ResetWorld.srv"
  DEPENDENCIES builtin_interfaces std_msgs action_msgs
)

ament_package()
