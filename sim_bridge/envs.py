"""Registers the Gymnasium ids: ``import sim_bridge.envs``, then
``gymnasium.make("skillgraph/TabletopSkill-v0", skill="A")``, ``"skillgraph/Stack-v0"`` or
``"skillgraph/Assembly-v0"``, and one part of the assembly as the whole task:
``"skillgraph/AssemblySpacerA-v0"`` (``GearA``, ``SpacerB``, ..., 100 actions) and one
shaft's two parts: ``"skillgraph/AssemblyShaftA-v0"`` (``ShaftB``, ``ShaftC``, 150 actions)."""

import gymnasium

gymnasium.register(id="skillgraph/TabletopSkill-v0", entry_point="sim_bridge.tabletop.gym_env:TabletopSkillEnv")
gymnasium.register(id="skillgraph/Stack-v0", entry_point="sim_bridge.stacking.env:StackEnv")
gymnasium.register(id="skillgraph/Assembly-v0", entry_point="sim_bridge.assembly.env:AssemblyEnv")

# One part alone (the SAC-Q diagnosis ladder's rung (b)): the env id says which, so every
# process that makes the env from a checkpoint's id (collection workers, evaluation) agrees.
PART_ENV_IDS: dict[str, str] = {}
for _part in ("spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c", "gear_c"):
    PART_ENV_IDS[_part] = f"skillgraph/Assembly{_part.title().replace('_', '')}-v0"
    gymnasium.register(id=PART_ENV_IDS[_part], entry_point="sim_bridge.assembly.env:AssemblyEnv",
                       kwargs={"task": _part, "max_steps": 100})
for _shaft in ("shaft_a", "shaft_b", "shaft_c"):
    PART_ENV_IDS[_shaft] = f"skillgraph/Assembly{_shaft.title().replace('_', '')}-v0"
    gymnasium.register(id=PART_ENV_IDS[_shaft], entry_point="sim_bridge.assembly.env:AssemblyEnv",
                       kwargs={"task": _shaft, "max_steps": 150})
