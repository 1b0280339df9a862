"""The sim bridge's ``reset_world`` service (skillgraph_interfaces/ResetWorld): simulation only.

A skill server resets the world to a goal's seed before it runs the task
(``ExecuteTask.seed``). The scene and the start pose are the seeded ones of ``skillgraph-eval``
(``sim_bridge.tabletop.skill_rollout.reset_for``); the sim's clock runs on (one step), so every
node of the graph keeps seeing monotonic stamps, and the response names the stamp of the reset
world's first state. Offered in free mode only: in lockstep a reset would
land between a state and the target that answers it.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node
from skillgraph_interfaces.srv import ResetWorld

from sim_bridge.tabletop.skill_rollout import reset_for
from sim_bridge.tabletop.skills import SSP_REGION, random_scene
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.errors import SkillgraphError
from skillgraph.seeding import check_seed, make_rng
from skillgraph.sim_stepper import SimStepper
from skillgraph.skill_ids import parse_task

__all__ = ["SERVICE", "reset_world", "serve_world_reset"]

SERVICE = "reset_world"  # relative: moves with the node's namespace


def reset_world(world: TabletopWorld, task: str, seed: int) -> int:
    """Seeded start for ``task``'s skills (a random scene for ``""``), the clock one step on
    (its first state gets a stamp of its own); returns that stamp (ns)."""
    skills = parse_task(task) if task else None
    seed = check_seed(seed, "seed")
    steps = world.control_steps
    if skills:
        reset_for(world, skills, seed)
    else:
        rng = make_rng(seed)
        world.reset(*SSP_REGION.sample(rng), scene=random_scene(rng))
    world.control_steps = steps + 1
    return world.sim_time_ns


def serve_world_reset(node: Node, world: TabletopWorld, stepper: SimStepper, free: bool,
                      counters: dict[str, int], on_reset: Callable[[], None]) -> None:
    """Offer ``reset_world`` on ``node``; ``on_reset`` runs after each reset (publish the new state)."""
    counters.setdefault("world_resets", 0)

    def handle(req: ResetWorld.Request, resp: ResetWorld.Response) -> ResetWorld.Response:
        if not free:
            resp.success, resp.message = False, "reset_world needs the sim in free mode (lockstep would break a step)"
            return resp
        try:
            stamp = reset_world(world, req.task, req.seed)
        except (SkillgraphError, KeyError, ValueError) as exc:
            resp.success, resp.message = False, f"reset refused: {exc}"
            node.get_logger().warning(resp.message)
            return resp
        stepper.hold(world.ee_pose())
        counters["world_resets"] += 1
        node.get_logger().info(f"world reset: task {req.task or '(random scene)'}, seed {req.seed}, "
                               f"scene {world.scene_state().as_dict()}")
        on_reset()
        resp.success, resp.message = True, ""
        resp.stamp.sec, resp.stamp.nanosec = divmod(stamp, 1_000_000_000)
        return resp

    node.create_service(ResetWorld, SERVICE, handle)
