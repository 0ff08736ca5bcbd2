"""A selector that kills its own Ray worker once, mid-episode: the fault of the Ray tests.

Named by entry point, ``tests.reliability.ray_plugins:DiesOnce:marker=PATH``; the test's
cluster has the repository root on ``PYTHONPATH`` so its workers import it.
"""

from __future__ import annotations

import os
import signal


def _in_ray_worker() -> bool:
    """Only a Ray worker dies: built or run anywhere else (the driver's checks, a local
    run) the selector is a plain fixed-m1."""
    try:
        import ray
    except ImportError:
        return False
    return ray.is_initialized() and ray.get_runtime_context().worker.mode == ray.WORKER_MODE


class DiesOnce:
    """Always model 0 (as ``fixed-m1``); at decision ``at_step`` of the first attempt (no
    ``marker`` file yet) it writes ``marker`` with its pid and SIGKILLs its process."""

    def __init__(self, marker: str, at_step: int = 3) -> None:
        self.marker, self.at_step = marker, int(at_step)
        self.name = "dies-once"
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.t = 0

    def select(self, obs: dict, info: dict) -> int:
        self.t += 1
        if self.t == self.at_step and _in_ray_worker() and not os.path.exists(self.marker):
            with open(self.marker, "w") as fh:
                fh.write(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return 0

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
