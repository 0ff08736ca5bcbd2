"""Worker pools that start safely and stop cleanly: the one pool every batch command uses.

``run_pool`` maps a function over tasks in worker processes. Every pool of the package
goes through it, so all of them:

- start workers with the ``spawn`` method (torch and pybullet must never be forked
  after import) and one torch thread each (one process per core);
- stop every worker when the parent gets SIGTERM or SIGINT (Ctrl-C), or when a task
  fails: workers ignore SIGINT themselves (the parent decides) and are terminated by
  the parent, and on Linux each worker asks the kernel for SIGTERM should its parent
  die without cleaning up (even by SIGKILL), so no worker outlives its run;
- turn the interruption into one ``Interrupted`` error (an ``AdoGymError``, printed as
  one line by the CLI) instead of a traceback per process.

``interruptible`` gives the same SIGTERM/SIGINT handling to work that runs in the parent
process alone.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from ado_gym.errors import AdoGymError

#: Seconds a terminated worker gets to exit before it is killed.
STOP_TIMEOUT_S = 5.0
_PR_SET_PDEATHSIG = 1


class Interrupted(AdoGymError):
    """The run was stopped by SIGINT or SIGTERM; its workers are gone.

    Attributes:
        signum: the signal. exit_code: the shell convention, 128 + signal number.
    """

    def __init__(self, signum: int, what: str = "run", resumable: bool = True) -> None:
        name = signal.Signals(signum).name
        hint = "; finished work is kept: rerun the same command to resume" if resumable else ""
        super().__init__(f"{what} interrupted by {name}{hint}")
        self.signum = signum
        self.exit_code = 128 + signum


class _Terminated(BaseException):
    """Raised in the main thread by the SIGTERM handler (like KeyboardInterrupt)."""


def _on_sigterm(signum, frame) -> None:
    raise _Terminated()


@contextlib.contextmanager
def interruptible(what: str = "run", resumable: bool = True):
    """SIGTERM and SIGINT inside the block become one ``Interrupted`` error.

    Without it SIGTERM kills the process at once (no cleanup runs) and Ctrl-C raises a
    ``KeyboardInterrupt`` with a traceback. Only the main thread can take signals; in
    any other thread, and in a pool's worker process (which must die on the SIGTERM its
    parent sends), the block runs unchanged.
    """

    if threading.current_thread() is not threading.main_thread() or (
        mp.parent_process() is not None
    ):
        yield
        return
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    except KeyboardInterrupt:
        raise Interrupted(signal.SIGINT, what, resumable) from None
    except _Terminated:
        raise Interrupted(signal.SIGTERM, what, resumable) from None
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _spawning():
    """Hold SIGINT and SIGTERM while workers are spawned, so neither lands mid-spawn.

    A spawned worker reads its start-up data from a pipe the parent writes at spawn; a
    signal that raised in the parent between the two closed the pipe under the worker,
    which then printed an ``EOFError`` traceback. So:

    - SIGINT is blocked in the mask, which the workers inherit: a Ctrl-C that reaches
      the whole process group cannot hit a worker before it ignores SIGINT. A SIGINT
      that arrives meanwhile is delivered to this process when the block ends.
    - SIGTERM is recorded by a handler and raised when the block ends (in the main
      thread only, where ``interruptible`` installed its handler). Not blocked in the
      mask: the workers must keep SIGTERM at its default, which ends them silently when
      the parent stops them.
    """
    old_mask = None
    if hasattr(signal, "pthread_sigmask"):
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    held: list[int] = []
    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        previous = signal.signal(signal.SIGTERM, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
        if old_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    if held:
        if callable(previous):
            previous(signal.SIGTERM, None)
        else:  # SIG_DFL or SIG_IGN (no handler of ours): as if the signal arrived now
            signal.raise_signal(signal.SIGTERM)


def _die_with_parent(parent_pid: int) -> None:
    """Linux: ask for SIGTERM when the parent dies; exit now if it already has."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)


def _init_worker(parent_pid: int, initializer, initargs) -> None:
    """Runs first in every worker: signals, one torch thread, then the pool's initializer."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: parent decides
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent_pid)
    one_thread()
    if initializer is not None:
        initializer(*initargs)


def one_thread() -> None:
    """One torch (and BLAS) thread in this worker: one process per core on 2 cores.

    Through the environment when torch is not imported yet (it reads OMP_NUM_THREADS
    when it loads), so a worker that never needs torch does not pay for importing it.
    """
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _stop(pool) -> None:
    """Cancel what is queued and end every worker now (terminate, then kill)."""
    procs = list(getattr(pool, "_processes", {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)  # shutdown forgets it
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(STOP_TIMEOUT_S)
            if p.is_alive():
                p.kill()
                p.join(STOP_TIMEOUT_S)
    # The pool's manager thread reaps the workers too; a worker it reaped is marked ended
    # only once it gets there, so wait for it (the workers are gone: it ends at once).
    if manager is not None:
        manager.join(STOP_TIMEOUT_S)


def run_pool(
    fn: Callable[[Any], Any],
    tasks: Iterable,
    workers: int = 2,
    *,
    on_result: Callable[[int, Any], None] | None = None,
    what: str = "run",
    resumable: bool = True,
    initializer: Callable | None = None,
    initargs: tuple = (),
) -> list:
    """``[fn(task) for task in tasks]``, computed in worker processes.

    Args:
        fn: a module-level function (it is pickled to the workers).
        tasks: its arguments, one per call.
        workers: processes; 1 (or a single task) runs in this process.
        on_result: called in this process as ``on_result(index, result)`` as each task
            finishes (progress bars, writing results as they come).
        what: names the run in the ``Interrupted`` message (e.g. ``"collect"``).
        resumable: the message says that a rerun resumes (the results are saved as they
            come); False for runs that keep nothing.
        initializer, initargs: run once in each worker (after the signal setup).

    Returns:
        The results in task order.

    Raises:
        Interrupted: SIGINT or SIGTERM arrived; every worker has been stopped.
        Exception: the first failing task's exception (or ``on_result``'s), after every
            worker has been stopped.
    """
    tasks = list(tasks)
    results: list = [None] * len(tasks)

    def done(i: int, result) -> None:
        results[i] = result
        if on_result is not None:
            on_result(i, result)

    with interruptible(what, resumable):
        if workers <= 1 or len(tasks) <= 1:
            if initializer is not None:
                initializer(*initargs)
            for i, task in enumerate(tasks):
                done(i, fn(task))
            return results

        pool = ProcessPoolExecutor(
            max_workers=min(workers, len(tasks)),
            mp_context=mp.get_context("spawn"),
            initializer=_init_worker,
            initargs=(os.getpid(), initializer, initargs),
        )
        try:
            with _spawning():  # workers start at submit; no signal lands mid-spawn
                futures = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
            for fut in as_completed(futures):
                done(futures[fut], fut.result())
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown(wait=True)
    return results
