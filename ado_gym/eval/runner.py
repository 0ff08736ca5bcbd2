"""Run a selector on an env for an episode and record what happened.

This is the loop ``ado-gym drive`` and the evaluation commands use: the env's
own control cycle with a selector in place of the agent.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class EpisodeRecord:
    """One episode.

    Attributes:
        selector, seed: what ran. metrics: the env's ``episode_metrics``.
        xy: (T, 2) driven positions at the control rate. models: (T - 1,) model per segment.
        actions: (steps,) model chosen per decision. errors: (steps, n) latest e_i per model.
        terrain: (steps,) class under the robot. progress_m: (steps,) arc length reached.
    """

    selector: str
    seed: int
    metrics: dict
    xy: np.ndarray
    models: np.ndarray
    actions: np.ndarray
    errors: np.ndarray
    terrain: np.ndarray
    progress_m: np.ndarray
    switches: list = dataclasses.field(default_factory=list)


def run_episode(env, selector, seed: int = 0, max_steps: int | None = None) -> EpisodeRecord:
    """One episode of ``selector`` on ``env`` (a plain or wrapped ``ADOOffroadEnv``)."""
    obs, info = env.reset(seed=seed)
    selector.reset(seed)
    base = env.unwrapped
    actions, errors, terrain, progress = [], [], [], []
    steps = 0
    while True:
        action = int(selector.select(obs, info))
        next_obs, reward, terminated, truncated, info = env.step(action)
        selector.update(obs, action, reward, next_obs, info)
        actions.append(action)
        errors.append(info["errors"])
        terrain.append(info["terrain_class"])
        progress.append(base._loop.loop.progress()[0])
        obs = next_obs
        steps += 1
        if terminated or truncated or (max_steps is not None and steps >= max_steps):
            break
    metrics = info.get("episode_metrics") or base._info({}, done=True,
                                                        outcome="limit")["episode_metrics"]
    acts = np.asarray(actions)
    switches = [int(i) for i in np.nonzero(np.diff(acts))[0] + 1]
    return EpisodeRecord(selector=selector.name, seed=seed, metrics=metrics,
                         xy=np.asarray(base._path_xy), models=np.asarray(base._path_models),
                         actions=acts, errors=np.asarray(errors), terrain=np.asarray(terrain),
                         progress_m=np.asarray(progress), switches=switches)
