"""One ADO episode across the test bunker, as arrays: what the determinism test compares
between this process, a spawned worker and a second interpreter.

``python -m tests.envs.hazard_episode OUT.npz`` (from the repository root) writes the
arrays of ``hazard_episode()`` to OUT.npz.
"""

from __future__ import annotations

import io
import sys

import numpy as np

from ado_gym.io import atomic_write_bytes
from ado_gym.policies.ado import ADOSelector
from ado_gym.workers import one_thread
from tests.courses import CourseEnv, bunker_course

#: Proactive ADO from an empty competence map on the lite planner (K = 256, H = 20), camera
#: perception (its classifier and map are part of what must repeat), no start jitter.
KW = dict(
    planner="lite",
    perception="camera",
    decision_every=10,
    competence_prior=None,
    start_jitter=0.0,
    stuck_seconds=3.0,
    max_seconds=6.0,
)
SEED = 5


def hazard_episode() -> dict[str, np.ndarray]:
    """Drive the bunker course to the episode's end: {name: array} of every step's action,
    reward, observation vectors, executed states and controls, and counterfactual errors,
    and the outcome (``outcome``, a 0-d str array)."""
    one_thread()
    import torch

    torch.set_num_threads(1)
    env = CourseEnv(bunker_course(), **KW)
    selector = ADOSelector(proactive=True)
    out: dict[str, list] = {
        k: [] for k in ("action", "reward", "competence", "terrain_ahead", "states", "controls")
    }
    out["errors"] = []
    try:
        obs, info = env.reset(seed=SEED)
        selector.reset(SEED)
        while True:
            action = selector.select(obs, info)
            obs, reward, terminated, truncated, info = env.step(action)
            out["action"].append(action)
            out["reward"].append(reward)
            out["competence"].append(np.r_[obs["competence"], obs["competence_map"]])
            out["terrain_ahead"].append(obs["terrain_ahead"])
            out["states"].append(info["cycle_states"])
            out["controls"].append(info["cycle_controls"])
            out["errors"].append(info["errors"])
            if terminated or truncated:
                break
    finally:
        env.close()
    arrays = {
        k: np.concatenate(v) if k in ("states", "controls") else np.array(v) for k, v in out.items()
    }
    arrays["outcome"] = np.array(info["outcome"])
    arrays["progress_m"] = np.array(info["progress_m"])
    return arrays


def main(path: str) -> None:
    buffer = io.BytesIO()
    np.savez(buffer, **hazard_episode())
    atomic_write_bytes(path, buffer.getvalue())


if __name__ == "__main__":
    main(sys.argv[1])
