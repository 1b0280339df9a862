"""Registers the Gymnasium ids: ``import sim_bridge.envs``, then
``gymnasium.make("skillgraph/TabletopSkill-v0", skill="A")``, ``"skillgraph/Stack-v0"`` or
``"skillgraph/Assembly-v0"``."""

import gymnasium

gymnasium.register(id="skillgraph/TabletopSkill-v0", entry_point="sim_bridge.tabletop.gym_env:TabletopSkillEnv")
gymnasium.register(id="skillgraph/Stack-v0", entry_point="sim_bridge.stacking.env:StackEnv")
gymnasium.register(id="skillgraph/Assembly-v0", entry_point="sim_bridge.assembly.env:AssemblyEnv")
