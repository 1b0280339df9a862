"""The PyBullet side of skillgraph: tabletop world, Cartesian controller, cameras,
skills' success detectors, scripted experts and the Gymnasium environment.

No rclpy here: the ``sim_bridge`` ROS node in ``ros_nodes`` wraps ``TabletopWorld``.
"""

import gymnasium

# Registered by id so `gymnasium.make("skillgraph/TabletopSkill-v0", skill="A")` works.
gymnasium.register(id="skillgraph/TabletopSkill-v0", entry_point="sim_bridge.gym_env:TabletopSkillEnv")
gymnasium.register(id="skillgraph/Stack-v0", entry_point="sim_bridge.stack_env:StackEnv")
