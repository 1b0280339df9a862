"""Managed (lifecycle) nodes, the way Nav2's are: :class:`ManagedNode`.

A skillgraph node is an ``rclpy.lifecycle.LifecycleNode`` with the standard ``lifecycle_msgs``
services (``~/change_state``, ``~/get_state``, ...), so ``ros2 lifecycle set /sim_bridge
configure``, a plain rclpy client or the launcher's manager (``ros_nodes.launch.lifecycle_manager``)
drive it. What each transition does here:

=============  ====================================================================================
configure      the node's ``configure()``: read and check its parameters, load its files, build its
               core machines. Nothing on the graph yet. Any failure (a bad parameter, a missing
               skill file) is FAILURE with a reason: logged, and written to
               ``$SKILLGRAPH_REPORT_DIR/<node>.configure-failed.txt`` when the launcher set that
               folder (``skillgraph.wire.faults.write_failure``) -- ChangeState answers only a bool,
               and a file in the run folder is one no stranger on the domain can forge.
activate       the node's ``activate()``: its publishers, subscriptions, timers, services and
               actions. The callbacks are those of an always-on node, so the hot path pays nothing
               for being managed (no "am I active?" test per message).
deactivate     the node's ``deactivate()`` (optional), then every entity created since activate is
               destroyed (found by comparing the node's entity lists: nothing to forget); the
               machines keep their state, so activate again resumes.
cleanup        the node's ``release()`` (the sim closes its world, the recorder its bag), and the
               parameter callbacks configure added are removed: configure may run again.
shutdown       release from any state (also on ``destroy_node``).
=============  ====================================================================================

A ChangeState request for a transition the current state has not (activate while unconfigured)
is answered "no" with a warning: rclpy's own callback raises there, which would end the node.

``autostart`` (a built-in parameter, like ``use_sim_time``; default true): the node configures and
activates itself as soon as it is built, so a node started by hand (``skillgraph-sim-bridge``,
``ros2 run``) runs at once, as with Nav2's autostart; a failure then ends the process with
run_node's exit codes (2 for a bad parameter, 1 otherwise). The launcher starts its nodes with
``autostart:=false`` and brings them up in order itself.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from ros_nodes.runtime.node_main import EXIT_ERROR, EXIT_USAGE, Param, ParameterError, declare_params
from skillgraph.errors import SkillgraphError
from skillgraph.wire import faults

__all__ = ["AUTOSTART", "ManagedNode", "TransitionCallbackReturn"]

AUTOSTART = Param("autostart", True, "configure and activate at once (false: wait for a lifecycle manager)")
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
# A node's entities, in the order deactivate destroys them, and how.
_KINDS = ("timers", "subscriptions", "services", "clients", "publishers", "guards", "waitables")
_DESTROY = {"timers": "destroy_timer", "subscriptions": "destroy_subscription", "services": "destroy_service",
            "clients": "destroy_client", "publishers": "destroy_publisher", "guards": "destroy_guard_condition"}


class ManagedNode(LifecycleNode):
    """A lifecycle node whose subclass says its name in the class line and fills three hooks::

        class SimBridge(ManagedNode, name="sim_bridge"):
            def configure(self) -> None: ...   # parameters, files, machines; raise to refuse
            def activate(self) -> None: ...    # publishers, subscriptions, timers, services
            def release(self) -> None: ...     # close what configure opened (optional)
    """

    node_name = ""

    def __init_subclass__(cls, name: str = "", **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.node_name = name or cls.node_name

    def __init__(self, name: str = "") -> None:  # name: for a node named at run time (the SAC-Q bridges)
        super().__init__(name or self.node_name)
        self._guard_change_state()
        self.autostart = bool(declare_params(self, [AUTOSTART])["autostart"])
        self.configured = self._configuring = False
        self.failure_code: int | None = None  # run_node's exit code for the last failed transition
        # The entities before activate: whatever is created after (in activate, or later, as the recorder's
        # subscriptions to newly discovered topics) is the active node's, destroyed at deactivate.
        self._before_activate: dict[str, list[Any]] | None = None
        self._param_callbacks: list[tuple[Callable[[Any], None], Any]] = []  # (remove, callback)

    def _guard_change_state(self) -> None:
        """rclpy's ChangeState callback raises RCLError for a transition the current state has not
        (activate while unconfigured), and that would end the node: answer "no" instead, as rclcpp does."""
        service = self._service_change_state  # rclpy's (LifecycleNodeMixin), the one its executor answers
        inner = service.callback

        def guarded(request: Any, response: Any) -> Any:
            try:
                return inner(request, response)
            except _rclpy.RCLError as exc:
                self.get_logger().warning(f"change_state refused: {exc}")
                response.success = False
                return response

        service.callback = guarded

    # -- the hooks ---------------------------------------------------------------------------
    def configure(self) -> None:
        """Read the parameters, load files, build the machines (raise to refuse, with the reason)."""

    def activate(self) -> None:
        """Create the node's publishers, subscriptions, timers and services."""

    def deactivate(self) -> None:
        """Before what the node created since activate is destroyed: forget it (optional)."""

    def release(self) -> None:
        """Close what :meth:`configure` opened (optional)."""

    @property
    def active(self) -> bool:
        return self._before_activate is not None

    # -- the transitions -----------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._param_callbacks.clear()
        self._configuring = True
        try:
            self.configure()
        except Exception as exc:  # noqa: BLE001 - any failure is the transition's FAILURE, with its reason
            self._forget_parameter_callbacks()
            return self._failed("configure", exc)
        finally:
            self._configuring = False
        self.configured = True
        self.get_logger().info("configured")
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._before_activate = self._entities()
        try:
            self.activate()
        except Exception as exc:  # noqa: BLE001 - FAILURE with the reason; what it made so far goes again
            self._destroy_active()
            return self._failed("activate", exc)
        self.get_logger().info("active")
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.deactivate()
        self._destroy_active()
        self.get_logger().info("deactivated: off the graph's data flow, state kept")
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_active()
        self._release()
        return SUCCESS

    def autostart_now(self) -> int | None:
        """With ``autostart``: configure and activate now. The exit code when that failed, else None."""
        if not self.autostart:
            self.get_logger().info("unconfigured, waiting for a lifecycle manager (autostart:=false)")
            return None
        for trigger in (self.trigger_configure, self.trigger_activate):
            if trigger() != SUCCESS:
                return self.failure_code or EXIT_ERROR
        return None

    def destroy_node(self) -> None:
        self._release()
        super().destroy_node()

    # -- bookkeeping -----------------------------------------------------------------------------
    # Those configure adds (read_params' checks and appliers) are noted, to be removed at cleanup;
    # rclpy's own (the time source's, added while Node.__init__ runs) stay.
    def add_on_set_parameters_callback(self, callback: Any) -> None:
        super().add_on_set_parameters_callback(callback)
        if getattr(self, "_configuring", False):
            self._param_callbacks.append((self.remove_on_set_parameters_callback, callback))

    def add_post_set_parameters_callback(self, callback: Any) -> None:
        super().add_post_set_parameters_callback(callback)
        if getattr(self, "_configuring", False):
            self._param_callbacks.append((self.remove_post_set_parameters_callback, callback))

    def _forget_parameter_callbacks(self) -> None:
        # A second configure adds its own: the first one's would check and apply twice.
        while self._param_callbacks:
            remove, callback = self._param_callbacks.pop()
            remove(callback)

    def _release(self) -> None:
        if self.configured:
            self.configured = False
            self._forget_parameter_callbacks()
            self.release()

    def _entities(self) -> dict[str, list[Any]]:
        return {kind: list(getattr(self, kind)) for kind in _KINDS}

    def _created_since(self, before: dict[str, list[Any]]) -> list[tuple[str, Any]]:
        old = {kind: set(map(id, entities)) for kind, entities in before.items()}
        return [(kind, e) for kind, entities in self._entities().items() for e in entities if id(e) not in old[kind]]

    def _destroy_active(self) -> None:
        """Destroy what was created since activate, timers first (no callback fires half torn down)."""
        if self._before_activate is None:
            return
        for kind, entity in self._created_since(self._before_activate):
            if not any(entity is e for e in getattr(self, kind)):
                continue  # gone already: a subscription's QoS event handlers (waitables) go with it
            if kind == "waitables" and callable(getattr(entity, "destroy", None)):
                entity.destroy()  # an action server: it removes itself from the node too
            elif kind == "waitables":
                self.remove_waitable(entity)
            else:
                getattr(self, _DESTROY[kind])(entity)
        self._before_activate = None

    def _failed(self, transition: str, exc: Exception) -> TransitionCallbackReturn:
        """Log why, leave the reason for the launcher, keep run_node's exit code for autostart."""
        known = isinstance(exc, SkillgraphError | OSError)
        reason = str(exc) if known else f"{type(exc).__name__}: {exc}"
        self.failure_code = EXIT_USAGE if isinstance(exc, ParameterError) else EXIT_ERROR
        self.get_logger().error(f"{transition} failed: {reason}" + ("" if known else "\n" + traceback.format_exc()))
        try:
            faults.write_failure(self.get_name(), transition, reason)
        except OSError as err:  # the manager then says the node gave no reason, and points at its log
            self.get_logger().error(f"cannot leave the reason for the launcher: {err}")
        return FAILURE
