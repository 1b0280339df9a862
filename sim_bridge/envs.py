"""Registers the Gymnasium ids: ``import sim_bridge.envs``, then
``gymnasium.make("skillgraph/TabletopSkill-v0", skill="A")``, ``"skillgraph/Stack-v0"`` or
``"skillgraph/Assembly-v0"`` (``StackPlace-v0`` and ``StackApproach-v0``: stacking with the
place intentions), and one part of the assembly as the whole task:
``"skillgraph/AssemblySpacerA-v0"`` (``GearA``, ``SpacerB``, ..., 100 actions) and one
shaft's two parts: ``"skillgraph/AssemblyShaftA-v0"`` (``ShaftB``, ``ShaftC``, 150 actions).
``"skillgraph/AssemblyGrasps-v0"``, ``"skillgraph/AssemblyShaftAGrasps-v0"``, ...: the same task
with a ``grasp_<p>`` intention per part of it; ``...Cues-v0`` (``AssemblyCues-v0``,
``AssemblyShaftACues-v0``, ...) appends the 0/1 cues of ``sim_bridge.assembly.observation.PREDICATE_LAYOUT``
to the state observation, and ``...GraspsCues-v0`` has both."""

import gymnasium

gymnasium.register(id="skillgraph/TabletopSkill-v0", entry_point="sim_bridge.tabletop.gym_env:TabletopSkillEnv")
gymnasium.register(id="skillgraph/Stack-v0", entry_point="sim_bridge.stacking.env:StackEnv")
# The same scene with the place intentions (place_over_red, release_on_red) before stack.
gymnasium.register(id="skillgraph/StackPlace-v0", entry_point="sim_bridge.stacking.env:StackEnv",
                   kwargs={"place_intentions": True})
# ... and with low_over_red between them: the approach from which letting go stacks.
gymnasium.register(id="skillgraph/StackApproach-v0", entry_point="sim_bridge.stacking.env:StackEnv",
                   kwargs={"place_intentions": ("place_over_red", "low_over_red", "release_on_red")})
# ... with the observation's 0/1 cues (over green, held, lifted, over red, low, on red, open) appended.
gymnasium.register(id="skillgraph/StackApproachCues-v0", entry_point="sim_bridge.stacking.env:StackEnv",
                   kwargs={"place_intentions": ("place_over_red", "low_over_red", "release_on_red"),
                           "predicates": True})
gymnasium.register(id="skillgraph/Assembly-v0", entry_point="sim_bridge.assembly.env:AssemblyEnv")
# ...Grasps-v0: the same task with a grasp intention per part (grasp_<p>, read from the
# observation); a name of its own, since the task without them stays current (its agents).
# ...Cues-v0: the observation's 0/1 cues (over each part, held, seated) appended; both: GraspsCues.
VARIANTS = {"": (False, False), "Grasps": (True, False), "Cues": (False, True), "GraspsCues": (True, True)}
for _suffix, (_grasps, _cues) in VARIANTS.items():
    if _suffix:
        gymnasium.register(id=f"skillgraph/Assembly{_suffix}-v0", entry_point="sim_bridge.assembly.env:AssemblyEnv",
                           kwargs={"grasp_intentions": _grasps, "predicates": _cues})
# ...SeatCues-v0: the cues and, after them, each part over its own seat (SEAT_CUE_LAYOUT).
gymnasium.register(id="skillgraph/AssemblySeatCues-v0", entry_point="sim_bridge.assembly.env:AssemblyEnv",
                   kwargs={"predicates": True, "seat_cues": True})

# One part alone (the SAC-Q diagnosis ladder's rung (b)): the env id says which, so every
# process that makes the env from a checkpoint's id (collection workers, evaluation) agrees.
PART_ENV_IDS: dict[str, str] = {}
for _task, _steps in [(p, 100) for p in ("spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c", "gear_c")] + \
        [(s, 150) for s in ("shaft_a", "shaft_b", "shaft_c")]:
    _name = _task.title().replace('_', '')
    PART_ENV_IDS[_task] = f"skillgraph/Assembly{_name}-v0"
    for _suffix, (_grasps, _cues) in VARIANTS.items():
        gymnasium.register(id=f"skillgraph/Assembly{_name}{_suffix}-v0",
                           entry_point="sim_bridge.assembly.env:AssemblyEnv",
                           kwargs={"task": _task, "max_steps": _steps, "grasp_intentions": _grasps,
                                   "predicates": _cues})
