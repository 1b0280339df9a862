cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# tf2_msgs of ros2/geometry2 (jazzy), built by ../build.py from the ros-jazzy-* wheels.
# Upstream's CMakeLists.txt less ADD_LINTER_TESTS and the ros1_bridge mapping rule.

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  "srv/FrameGraph.srv"
  "action/LookupTransform.action"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_package()
