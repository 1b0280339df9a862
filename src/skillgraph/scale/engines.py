"""Where independent jobs run: a local process pool, or Ray (one machine or a cluster).

``job_pool(engine, workers, initializer, initargs)`` is a context manager yielding an object
with ``submit(fn, *args) -> concurrent.futures.Future``, like ``ProcessPoolExecutor``:

* ``"local"``: a ``ProcessPoolExecutor`` of forked processes, each running ``initializer``
  once (what ``skillgraph-eval`` always did);
* ``"ray"``: ``workers`` Ray actors, each running ``initializer`` once in its own process and
  then the jobs sent to it. ``address=None`` starts Ray on this machine for the run
  (``ray.init`` with ``workers`` CPUs, no dashboard) and stops it after; ``"auto"`` or
  ``host:port`` joins a running cluster (``ray start --head`` ...), whose actors may sit on
  any of its nodes. An address that does not answer fails within ``connect_timeout_s`` with
  the address named, and nothing is left running.

``RayPool.share(obj)`` stores a large argument (a policy snapshot for many episode jobs)
once in Ray's object store; the local pool has no ``share`` and pickles it with each job.

Jobs must be deterministic functions of their arguments and of the worker's initial state
(the evaluator's are: every trial resets its world from its seed), so which worker runs a
job -- and on which engine -- never changes its result. A Ray actor that dies is replaced
and its job sent again (``restarts`` counts them).

The core imports Ray only when the Ray engine is asked for.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

from skillgraph.errors import SkillgraphError

ENGINES = ("local", "ray")


class EngineError(SkillgraphError, RuntimeError):
    """An engine that cannot be used: unknown, not installed, or a cluster that does not answer."""


def check_engine(engine: str, workers: int, address: str | None) -> None:
    if engine not in ENGINES:
        raise EngineError(f"unknown engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if workers < 1:
        raise EngineError(f"workers must be >= 1, got {workers}")
    if address is not None and engine != "ray":
        raise EngineError("--ray-address needs --engine ray")


def _probe(address: str, timeout_s: float) -> None:
    """Fail fast (EngineError) when ``host:port`` accepts no connection within ``timeout_s``:
    ``ray.init`` itself would retry for minutes."""
    host, sep, port = address.rpartition(":")
    if address == "auto" or not sep:
        return
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except (OSError, ValueError) as exc:
        raise EngineError(f"Ray cluster at {address} does not answer ({exc}); start one with "
                          f"'ray start --head' or leave --ray-address out to run Ray on this machine") from None


class RayPool:
    """``workers`` Ray actors behind a ``submit`` that returns concurrent futures."""

    def __init__(self, workers: int, initializer: Callable[..., object] | None, initargs: Sequence[Any]) -> None:
        import ray

        @ray.remote(num_cpus=1)
        class _Worker:
            def __init__(self, init: Callable[..., object] | None, args: tuple[Any, ...]) -> None:
                if init is not None:
                    init(*args)

            def run(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
                # Arguments put once with share() arrive as references: fetch them here.
                return fn(*[ray.get(a) if isinstance(a, ray.ObjectRef) else a for a in args])

            def node(self) -> str:
                return f"{ray.get_runtime_context().get_node_id()}:{os.getpid()}"

        self._ray = ray
        self._cls = _Worker
        self._init = (initializer, tuple(initargs))
        # mypy keeps a decorated class's own type (it ignores class decorators): ray.remote made it an ActorClass
        self._actors = [_Worker.remote(*self._init) for _ in range(workers)]  # type: ignore[attr-defined]
        self._next = itertools.cycle(range(workers))
        self._lock = threading.Lock()
        self.restarts = 0

    def share(self, obj: Any) -> Any:
        """``obj`` stored once in Ray's object store, for many jobs' arguments (a policy
        snapshot sent with every episode job is copied once, not once per job)."""
        return self._ray.put(obj)

    def placement(self) -> list[str]:
        """node id:pid of every actor (which nodes of a cluster the work went to)."""
        return self._ray.get([a.node.remote() for a in self._actors])

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        out: Future[Any] = Future()
        self._send(out, fn, args, tries=3)
        return out

    def _send(self, out: Future[Any], fn: Callable[..., Any], args: tuple[Any, ...], tries: int) -> None:
        with self._lock:
            slot = next(self._next)
            actor = self._actors[slot]
        ref = actor.run.remote(fn, args)

        def done(fut: Future[Any]) -> None:
            try:
                out.set_result(fut.result())
            except self._ray.exceptions.RayActorError as exc:
                if tries <= 1:
                    out.set_exception(EngineError(f"Ray worker died {3} times running {fn.__name__}: {exc}"))
                    return
                with self._lock:  # replace the dead actor, then send the job again
                    if self._actors[slot] is actor:
                        self._actors[slot] = self._cls.remote(*self._init)  # type: ignore[attr-defined]  # as above
                        self.restarts += 1
                self._send(out, fn, args, tries - 1)
            except BaseException as exc:  # noqa: BLE001 - the job's own error, delivered to the caller
                out.set_exception(exc)

        ref.future().add_done_callback(done)

    def kill_one(self) -> None:
        """Kill one actor (for tests of the restart path)."""
        self._ray.kill(self._actors[0], no_restart=True)


@contextlib.contextmanager
def ray_runtime(workers: int, address: str | None = None, connect_timeout_s: float = 30.0) -> Iterator[Any]:
    """Ray for a block: started on this machine with ``workers`` CPUs (``address=None``) or
    joined at ``address``, and stopped at the end when this block started it; yields the
    ``ray`` module. An address that does not answer fails (EngineError) within ``connect_timeout_s``."""
    try:
        import ray
    except ImportError as exc:
        raise EngineError(f"--engine ray needs the ray package ({exc}): pip install 'ray==2.60.0'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address is not None:
            _probe(address, connect_timeout_s)
        kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        try:
            if address is None:
                # Ray runs its workers at nice 15 by default: on a machine busy with other work
                # (training beside an evaluation) they then got ~2 % of a core and importing torch
                # took 83 s instead of 3 (measured). This run's workers are the work.
                os.environ.setdefault("RAY_worker_niceness", "0")
                ray.init(num_cpus=workers, **kwargs)
            else:
                ray.init(address=address, **kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            with contextlib.suppress(Exception):
                ray.shutdown()
            raise EngineError(f"cannot join the Ray cluster at {address}: {exc}") from None
    try:
        yield ray
    finally:
        if started_here:
            ray.shutdown()


@contextlib.contextmanager
def job_pool(engine: str, workers: int, initializer: Callable[..., object] | None = None,
             initargs: Sequence[Any] = (), address: str | None = None,
             connect_timeout_s: float = 30.0) -> Iterator[Any]:
    """The pool of ``engine`` (module docstring); shut down, with its processes, on exit."""
    check_engine(engine, workers, address)
    if engine == "local":
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork"), initializer=initializer,
                                 initargs=tuple(initargs)) as pool:
            yield pool
        return
    with ray_runtime(workers, address, connect_timeout_s):
        yield RayPool(workers, initializer, initargs)
