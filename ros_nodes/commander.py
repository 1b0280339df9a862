"""``SkillCommander``: drive a skill server (``skillgraph serve``) from Python, as
nav2_simple_commander drives Nav2.

    from ros_nodes.commander import SkillCommander

    with SkillCommander(domain_id=7) as sc:          # the domain `skillgraph serve` prints
        result = sc.run_task("ABCD", seed=3, feedback=print)
        print(result.completed, [(o.skill, o.success) for o in result.outcomes])

        handle = sc.send_task("AB")                   # non-blocking: cancel or preempt it
        sc.cancel(handle)

Goals go to the ``execute_task`` action (skillgraph_interfaces/ExecuteTask) of the
sequencer; discovery is the graph's own (this host, the launcher's Fast DDS profile). Every
wait is bounded and raises :class:`CommanderError` saying what did not come.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

from skillgraph.errors import SkillgraphError

__all__ = ["CommanderError", "GoalRun", "SkillCommander"]


class CommanderError(SkillgraphError):
    """A goal the server refused, or an answer that did not come in time."""


@dataclass
class GoalRun:
    """One goal sent: its rclpy goal handle, the feedback so far, and (once done) its result and status."""

    handle: Any
    feedback: list[Any] = field(default_factory=list)
    result: Any = None
    status: int | None = None  # action_msgs/GoalStatus.STATUS_*


class SkillCommander:
    """A client of one skill server's ``execute_task`` action on ``domain_id`` (default: ROS_DOMAIN_ID, or 0).

    ``namespace``: the server's (``skillgraph serve --namespace``), e.g. ``/robot1``."""

    def __init__(self, domain_id: int | None = None, namespace: str = "", server_timeout_s: float = 30.0) -> None:
        from rclpy.action import ActionClient
        from skillgraph_interfaces.action import ExecuteTask

        from ros_nodes.runtime.context import RclpyContext
        from ros_nodes.runtime.domains import client_domain

        domain = client_domain(domain_id)  # the graph's own discovery, before rclpy.init
        self._ros = RclpyContext(domain)
        self.node = self._ros.node("skill_commander")
        self._Goal = ExecuteTask.Goal
        action = f"{namespace.rstrip('/')}/execute_task" if namespace else "execute_task"
        self.client = ActionClient(self.node, ExecuteTask, action)
        if not self._spin_until(self.client.server_is_ready, server_timeout_s):
            self.close()
            raise CommanderError(f"no skill server ({action}) on ROS domain {domain} within {server_timeout_s:g} s: "
                                 "start one with `skillgraph serve`")

    # -- goals ---------------------------------------------------------------------------------
    def send_task(self, task: str = "", skills: list[str] | None = None, seed: int = -1, policy: str = "",
                  feedback: Callable[[Any], None] | None = None, timeout_s: float = 10.0) -> GoalRun:
        """Send a goal and wait until the server accepts it; CommanderError when it rejects it."""
        goal = self._Goal(task=task, skills=list(skills or []), policy=policy, seed=int(seed))
        run = GoalRun(handle=None)

        def on_feedback(msg: Any) -> None:
            run.feedback.append(msg.feedback)
            if feedback is not None:
                feedback(msg.feedback)

        future = self.client.send_goal_async(goal, feedback_callback=on_feedback)
        if not self._spin_until(future.done, timeout_s):
            raise CommanderError(f"the server did not answer the goal {task or skills} within {timeout_s:g} s")
        run.handle = future.result()
        if not run.handle.accepted:
            raise CommanderError(f"the server rejected the goal {task or skills} (its log says why)")
        return run

    def wait(self, run: GoalRun, timeout_s: float = 300.0) -> Any:
        """The goal's result, once it ended (succeeded, aborted, canceled)."""
        future = run.handle.get_result_async()
        if not self._spin_until(future.done, timeout_s):
            raise CommanderError(f"no result within {timeout_s:g} s")
        run.result, run.status = future.result().result, future.result().status
        return run.result

    def run_task(self, task: str = "", skills: list[str] | None = None, seed: int = -1, policy: str = "",
                 feedback: Callable[[Any], None] | None = None, timeout_s: float = 300.0) -> Any:
        """Send a goal and wait for its result (``ExecuteTask.Result``: outcomes, completed, message)."""
        return self.wait(self.send_task(task, skills, seed, policy, feedback), timeout_s)

    def cancel(self, run: GoalRun, timeout_s: float = 10.0) -> bool:
        """Ask the server to cancel ``run``; True when it accepted (the result then says canceled)."""
        future = run.handle.cancel_goal_async()
        if not self._spin_until(future.done, timeout_s):
            raise CommanderError(f"the server did not answer the cancel within {timeout_s:g} s")
        return bool(future.result().goals_canceling)

    def spin(self, seconds: float) -> None:
        """Process feedback for ``seconds``."""
        self._ros.spin_for(seconds)

    # -- plumbing --------------------------------------------------------------------------------
    def _spin_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        try:
            self._ros.spin_until(predicate, timeout_s)
        except TimeoutError:
            return False
        return True

    def close(self) -> None:
        self._ros.close()

    def __enter__(self) -> SkillCommander:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
