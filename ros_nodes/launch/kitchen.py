"""``skillgraph run --scene kitchen``: the shared nodes on Franka Kitchen, with the kitchen bridge.

    skillgraph run --scene kitchen                       # the D4RL task, shipped skills and agent
    skillgraph run --scene kitchen --task "microwave kettle bottom_burner light_switch" --seed 3
    skillgraph run --scene kitchen --policy expert --task kettle --seed 4 --record   # a demonstration

The graph: kitchen_bridge + skill_executor + sequencer (+ skill_refiner for sac-n-gmm, which reads
the bridge's gripper camera every step, + the recorder), the executor, refiner and sequencer the
tabletop's own with ``scene:=kitchen``; sac-n-gmm's refiner is the shipped kitchen agent
(``policies/kitchen/sac_n_gmm/agent``) unless ``--refiner`` names another; or,
with ``--policy expert``, the kitchen's scripted expert (``ros_nodes.kitchen_expert_node``) in the
executor's place, for one skill. Each run gets a run folder as on the tabletop.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from policies import KITCHEN_SAC_N_GMM_AGENT, skills_dir
from ros_nodes.launch.launcher import (
    LaunchError,
    RunResult,
    _new_run_dir,
    _recorder_params,
    _run_domain,
    _run_graph,
    _str_list,
)
from sim_bridge.kitchen.scene import KITCHEN
from skillgraph.seeding import check_seed
from skillgraph.skill_ids import KITCHEN_D4RL_TASK, KITCHEN_SKILLS
from skillgraph.wire import topics as tn

__all__ = ["KitchenRunSpec", "agent_ships", "run_kitchen"]

POLICIES = ("n-gmm", "sac-n-gmm", "expert")


def agent_ships() -> bool:
    """Whether the kitchen's SAC-N-GMM agent is where sac-n-gmm looks by default."""
    return (KITCHEN_SAC_N_GMM_AGENT / "agent.json").is_file()


@dataclass(frozen=True)
class KitchenRunSpec:
    task: str = KITCHEN_D4RL_TASK
    seed: int = 0
    policy: str = "n-gmm"
    refiner: str = "none"  # a refiner policy (file or agent folder) for sac-n-gmm; none: the shipped agent
    mode: str = "lockstep"
    skills_dir: str | Path = ""
    record: bool = False
    recorder: dict = field(default_factory=dict)
    static_every: int = 10
    out: Path | str = Path("recordings/runs")
    domain_id: int | None = None
    connect_timeout_s: float = 60.0
    timeout_s: float = 900.0

    def __post_init__(self) -> None:
        ids = KITCHEN_SKILLS.parse_task(self.task)  # UnknownSkillError names the bad one
        object.__setattr__(self, "seed", check_seed(self.seed))
        if self.policy not in POLICIES:
            raise LaunchError(f"--scene kitchen runs --policy {', '.join(POLICIES)}, not {self.policy}")
        if self.policy == "expert" and len(ids) != 1:
            raise LaunchError(f"--policy expert demonstrates one skill: --task names {len(ids)} ({self.task})")
        if self.policy == "sac-n-gmm" and self.refiner == "none":
            if not agent_ships():
                raise LaunchError(f"--scene kitchen --policy sac-n-gmm: no kitchen agent at {KITCHEN_SAC_N_GMM_AGENT}; "
                                  "give --refiner <a kitchen agent folder> or use --policy n-gmm")
            object.__setattr__(self, "refiner", str(KITCHEN_SAC_N_GMM_AGENT))
        if self.mode not in ("lockstep", "free"):
            raise LaunchError(f"mode must be lockstep or free, got {self.mode!r}")
        if self.record:
            _recorder_params(self.recorder)
        elif self.recorder:
            raise LaunchError("recorder options need --record")

    @property
    def executor(self) -> str:
        return "kitchen_expert" if self.policy == "expert" else "skill_executor"

    @property
    def refined(self) -> bool:
        return self.policy == "sac-n-gmm"

    def recorder_reads(self, topic: str) -> bool:
        """Whether the recorder subscribes to ``topic`` (the tabletop launcher's rule): one told to record
        other topics never does, and a start-up wait that named it would wait out its timeout."""
        include = self.recorder.get("include") or []
        return self.record and (not include or any(re.fullmatch(p, topic) for p in include))

    def nodes(self, run_dir: Path) -> dict[str, dict]:
        folder = str(self.skills_dir or skills_dir("kitchen"))
        lim = KITCHEN.safety
        entry = "never" if self.policy == "expert" else "auto"  # the expert plans its own approach
        pose_readers = ([self.executor] + ["sequencer"] * (self.policy != "expert") + ["skill_refiner"] * self.refined
                        + ["recorder"] * self.recorder_reads(tn.EE_POSE))
        progress_readers = ([self.executor] * (self.mode == "lockstep" or self.policy == "expert")
                            + ["skill_refiner"] * self.refined
                            + ["recorder"] * self.recorder_reads(tn.SEQUENCER_PROGRESS))
        nodes: dict[str, dict] = {
            "kitchen_bridge": {"seed": self.seed, "mode": self.mode, "static_every": self.static_every,
                               "image_every": 1 if self.refined else 0,  # the refiner's image at each decision
                               "wait_for_nodes": _str_list(pose_readers), "wait_for_subscribers": len(pose_readers),
                               "wait_for_recorder": self.record},
            self.executor: ({"skill": self.task.strip(), "seed": self.seed} if self.policy == "expert" else
                            {"scene": "kitchen", "skills_dir": folder, "lockstep": self.mode == "lockstep",
                             "sync_refiner": self.refined and self.mode == "lockstep", "entry": "auto",
                             # the scene's step limits (the executor's defaults are the tabletop's)
                             "max_lead_m": lim.max_lead_m, "max_speed_m_s": lim.max_speed_m_s,
                             "max_accel_m_s2": lim.max_accel_m_s2}),
            "sequencer": {"scene": "kitchen", "task": self.task, "result_path": str(run_dir / "result.json"),
                          "entry": entry, "expected_nodes": _str_list(progress_readers),
                          "expected_subscribers": len(progress_readers), "wait_for_recorder": self.record},
        }
        if self.refined:
            nodes["skill_refiner"] = {"scene": "kitchen", "policy": self.refiner, "skills_dir": folder,
                                      "use_image": True, "seed": self.seed}
        if self.record:
            nodes["recorder"] = {"output": str(run_dir / "bag"), "compress": True, **_recorder_params(self.recorder)}
            if self.recorder.get("include"):  # the start-up waits cover only the topics it records
                for name in ("kitchen_bridge", "sequencer"):
                    nodes[name]["recorder_include"] = _str_list(self.recorder["include"])
        return nodes


def run_kitchen(spec: KitchenRunSpec, log=print) -> RunResult:
    """Run the kitchen graph ``spec`` describes in a new run folder and a domain of its own."""
    name = "_".join(KITCHEN_SKILLS.parse_task(spec.task))
    run_dir = _new_run_dir(spec.out, f"kitchen_{name}_seed{spec.seed}"[:120])
    res = RunResult(spec.task, spec.seed, run_dir, bag=run_dir / "bag" if spec.record else None)
    what = f"kitchen task {' -> '.join(KITCHEN_SKILLS.parse_task(spec.task))} ({spec.policy})"
    with _run_domain(spec.domain_id, run_dir) as domain_id:
        return _run_graph(spec.nodes(run_dir), run_dir, domain_id, res, "sequencer", what, spec.connect_timeout_s,
                          spec.timeout_s, log, started_by=tn.SEQUENCER_PROGRESS)
