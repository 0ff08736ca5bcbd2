"""Run a selector on an env for an episode and record what happened.

This is the loop ``ado-gym drive`` and the evaluation commands use: the env's
own control cycle with a selector in place of the agent.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ado_gym.errors import AdoGymError
from ado_gym.eval.logs import LogRecorder


@dataclasses.dataclass
class EpisodeRecord:
    """One episode.

    Attributes:
        selector, seed: what ran. metrics: the env's ``episode_metrics``.
        xy: (T, 2) driven positions at the control rate, m, world frame, and models: (T - 1,)
            model per segment: the env's ``driven_path`` (empty on the log-replay env).
        actions: (steps,) model chosen per decision. errors: (steps, n) latest e_i per model.
        budgets: (steps,) budget index per decision on a joint-action env, else None.
        terrain: (steps,) class under the robot. progress_m: (steps,) arc length reached.
        log: the per-step arrays of ``eval.logs`` when recorded, else None.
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
    log: dict | None = None
    budgets: np.ndarray | None = None


def run_episode(
    env,
    selector,
    seed: int = 0,
    max_steps: int | None = None,
    options: dict | None = None,
    record_log: bool = False,
) -> EpisodeRecord:
    """One episode of ``selector`` on ``env`` (a plain or wrapped ``ADOOffroadEnv``, or a
    log-replay env without ``record_log``).

    Args:
        options: ``env.reset`` options (e.g. ``competence_prior``).
        record_log: also keep the per-step arrays of ``eval.logs`` in ``record.log``.
    """
    obs, info = env.reset(seed=seed, options=options)
    selector.reset(seed)
    base = env.unwrapped
    recorder = None
    if record_log:
        recorder = LogRecorder(
            [1000 * base.latency.nominal(i) for i in range(base.n)],
            base.model_names,
            [1000 * r for r in base.latency.replay_s],
            base.config.inactive_every,
            budgets=base.budgets,
            budget_latency_ms=(
                None if base.latency.budget_s is None else 1000 * np.asarray(base.latency.budget_s)
            ),
        )
        recorder.begin(info)
    actions, errors, terrain, progress, budgets = [], [], [], [], []
    steps = 0
    while True:
        action = selector.select(obs, info)  # a model index, or (model, budget)
        action = np.asarray(action) if np.ndim(action) else action  # the env checks it
        try:
            next_obs, reward, terminated, truncated, info = env.step(action)
        except AdoGymError as exc:  # a bad action: name the selector that chose it
            raise AdoGymError(f"selector {selector.name!r} chose {action!r}: {exc}") from exc
        selector.update(obs, action, reward, next_obs, info)
        if recorder is not None:
            recorder.add(obs, info["active_model"], reward, info, next_obs)
        actions.append(info["active_model"])
        budgets.append(info.get("active_budget"))
        errors.append(info["errors"])
        terrain.append(info["terrain_class"])
        progress.append(info["progress_m"])
        obs = next_obs
        steps += 1
        if terminated or truncated or (max_steps is not None and steps >= max_steps):
            break
    metrics = info.get("episode_metrics") or base.episode_metrics("limit")
    path_xy, path_models = base.driven_path  # empty on the log-replay env
    acts = np.asarray(actions)
    switches = [int(i) for i in np.nonzero(np.diff(acts))[0] + 1]
    return EpisodeRecord(
        selector=selector.name,
        seed=seed,
        metrics=metrics,
        xy=path_xy,
        models=path_models,
        actions=acts,
        errors=np.asarray(errors),
        terrain=np.asarray(terrain),
        progress_m=np.asarray(progress),
        switches=switches,
        log=recorder.arrays() if recorder is not None else None,
        # the log-replay env has no budget action
        budgets=None if getattr(base, "budgets", None) is None else np.asarray(budgets),
    )
