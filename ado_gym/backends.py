"""Where batch work runs: local worker processes or a Ray cluster, behind one call.

``run_tasks(fn, tasks, ...)`` is ``[fn(task) for task in tasks]``; every batch command
(``compare``, ``drive-table``, ``adapt``, ``sweep``, ``train-selector --seeds``) calls it.

- ``backend="local"`` (the default) is ``workers.run_pool``: spawned processes on this
  machine, stopped cleanly on Ctrl-C or SIGTERM.
- ``backend="ray"`` runs each task as a Ray task (``ray.remote``), on a new Ray instance
  of this machine (``address=None``) or on a running cluster (``address="auto"`` or
  ``"HOST:PORT"``, as ``ray.init`` takes it). Each task asks for one CPU, so Ray runs as
  many at once as the cluster has cores; each worker process sets one torch and BLAS
  thread (``workers.one_thread``) before the task's initializer. A worker that dies
  (killed, out of memory, its node lost) is retried up to ``max_retries`` times; an
  exception raised by the task itself is not retried and is re-raised here as itself.

Results come back to this process (the driver) in task order, and ``on_result`` sees
each one as it finishes. Callers write files only there, so a worker on another node
needs no shared file system, and a worker killed mid-task leaves nothing in the output
folder. Ray is an optional dependency (``pip install -e '.[ray]'``); asking for it
without it installed is an ``AdoGymError``.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import signal
import socket
import threading
from collections.abc import Callable, Iterable
from typing import Any

from ado_gym.errors import AdoGymError, ConfigError
from ado_gym.workers import Interrupted, interruptible, one_thread, run_pool

BACKENDS = ("local", "ray")
#: Retries of a task whose Ray worker died (not of a task that raised).
MAX_RETRIES = 3
#: What to install for the Ray backend (the extra of pyproject.toml).
RAY_INSTALL = "pip install -e '.[ray]'"


def check_backend(backend: str, address: str | None = None) -> None:
    """A known backend, and ``address`` only with Ray; Ray importable and the address
    answering (``check_reachable``) when asked for.

    Raises:
        ConfigError: naming the bad value, or the install command when Ray is missing.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ConfigError("--address is the Ray cluster's: use it with --backend ray")
    if backend == "ray":
        import_ray()
        check_reachable(address)


def import_ray():
    """The ``ray`` module, or a one-line ``ConfigError`` naming the install command."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            f"--backend ray needs Ray, which is not installed; install it with `{RAY_INSTALL}`"
        ) from None
    return ray


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Iterable,
    workers: int = 2,
    *,
    backend: str = "local",
    address: str | None = None,
    on_result: Callable[[int, Any], None] | None = None,
    what: str = "run",
    resumable: bool = True,
    initializer: Callable | None = None,
    initargs: tuple = (),
    max_retries: int = MAX_RETRIES,
    shared=None,
) -> list:
    """``[fn(task) for task in tasks]`` on ``backend``; see the module docstring.

    Args:
        fn: a module-level function (pickled to the workers).
        workers: local processes (``backend="local"``); with Ray, the CPUs of a new
            local instance (``address=None``); ignored on an existing cluster, which
            runs as many tasks at once as it has CPUs.
        address: Ray only: None starts a Ray instance on this machine for this run;
            ``"auto"`` or ``"HOST:PORT"`` connects to a running cluster.
        on_result, what, resumable, initializer, initargs: as ``workers.run_pool``.
        max_retries: Ray only: reruns of a task whose worker died.
        shared: if not None, a large argument every task needs: ``fn(shared, task)`` is
            called instead. Ray stores it once in the object store (each node fetches
            it once, numpy arrays without a copy); locally it goes with each task.

    Returns:
        The results in task order.

    Raises:
        Interrupted: SIGINT or SIGTERM arrived; every task has been stopped.
        AdoGymError: a task's worker died more than ``max_retries`` times.
        Exception: the first failing task's own exception (or ``on_result``'s).
    """
    check_backend(backend, address)
    if backend == "local":
        if shared is not None:
            fn = functools.partial(_with_shared, fn, shared)
        return run_pool(
            fn,
            tasks,
            workers,
            on_result=on_result,
            what=what,
            resumable=resumable,
            initializer=initializer,
            initargs=initargs,
        )
    return _run_ray(
        fn,
        list(tasks),
        workers,
        address,
        on_result,
        (what, resumable),
        (initializer, initargs),
        max_retries,
        shared,
    )


def _with_shared(fn, shared, task):
    return fn(shared, task)


#: Initializers already run in this (Ray worker) process: Ray reuses a worker for many
#: tasks, and an initializer (e.g. torch threads) is meant to run once per process.
_INITIALIZED: set = set()


def _call(fn, task, initializer, initargs, *shared):
    """What a Ray worker runs: one thread, the initializer once per process, the task
    (``fn(shared, task)`` when a shared argument came along: Ray resolved its ref)."""
    one_thread()
    key = (initializer, initargs)
    if initializer is not None and key not in _INITIALIZED:
        initializer(*initargs)
        _INITIALIZED.add(key)
    return fn(*shared, task)


#: Seconds to wait for a cluster's head to answer before giving up on ``--address``.
CONNECT_TIMEOUT_S = 5.0


def check_reachable(address: str | None) -> None:
    """A ``HOST:PORT`` address answers on TCP, checked before ``ray.init``, which would
    otherwise retry for minutes; ``None``, ``auto`` and ``ray://`` addresses are Ray's.

    Raises:
        ConfigError: naming the address and what to do.
    """
    if address is None or address in ("auto", "local") or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"--address must be 'auto' or HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ConfigError(
            f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); "
            "start one with `ray start --head` or check the address"
        ) from None


@contextlib.contextmanager
def ray_session(address: str | None, workers: int):
    """Ray connected for the block: a new instance of this machine (``address=None``,
    ``workers`` CPUs), or the cluster at ``address``; an instance already connected in
    this process (e.g. a test's cluster) is used as it is and left running."""
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    kwargs = {"num_cpus": workers} if address is None else {}
    check_reachable(address)
    try:
        ray.init(
            address="local" if address is None else address,
            include_dashboard=False,
            logging_level=logging.WARNING,
            **kwargs,
        )
    except (OSError, ValueError, RuntimeError, ray.exceptions.RayError) as exc:
        where = "a new local instance" if address is None else f"the cluster at {address}"
        raise ConfigError(
            f"--backend ray: cannot start or join {where} ({' '.join(str(exc).split())})"
        ) from None
    try:
        yield ray
    finally:
        ray.shutdown()


def _run_ray(fn, tasks, workers, address, on_result, naming, init, max_retries, shared) -> list:
    what, resumable = naming
    initializer, initargs = init
    results: list = [None] * len(tasks)
    if not tasks:
        return results
    # Ray first: ``ray.init`` installs signal handlers of its own, which ``interruptible``
    # must override for Ctrl-C and SIGTERM to stop the run with one line
    with (
        ray_session(address, workers) as ray,
        interruptible(what, resumable),
        _sigterm_as_keyboard_interrupt(what, resumable),
    ):
        remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_call)
        extra = () if shared is None else (ray.put(shared),)
        refs = [remote.remote(fn, task, initializer, initargs, *extra) for task in tasks]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    results[index[ref]] = value = _get(ray, ref, what, max_retries)
                    if on_result is not None:
                        on_result(index[ref], value)
        except BaseException:
            for ref in pending:  # stop what still runs: nothing of it is kept
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise
    return results


@contextlib.contextmanager
def _sigterm_as_keyboard_interrupt(what: str, resumable: bool):
    """SIGTERM raised as ``KeyboardInterrupt`` for the block, then reported as SIGTERM.

    Ray's ``ray.wait`` (Cython) passes a ``KeyboardInterrupt`` from a signal handler on, but
    turns any other exception raised there into a ``SystemError``; so the handler raises
    the one it knows, and this block names the signal that came.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []

    def on_sigterm(signum, frame):
        came.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    except KeyboardInterrupt:
        if came:
            raise Interrupted(signal.SIGTERM, what, resumable) from None
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)


def _get(ray, ref, what: str, max_retries: int):
    """A task's result; its own exception re-raised as itself, a dead worker as one line."""
    from ray.exceptions import RayTaskError, WorkerCrashedError

    try:
        return ray.get(ref)
    except RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from None
        raise
    except WorkerCrashedError as exc:
        raise AdoGymError(
            f"{what}: a Ray worker died {max_retries + 1} times running one task "
            f"({' '.join(str(exc).split())[:200]}); rerun the command to resume"
        ) from None
