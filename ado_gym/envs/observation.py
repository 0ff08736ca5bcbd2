"""The observation layout of ``ADOOffroadEnv``: one definition for the env, selectors and tests.

The observation is a ``Dict`` of flat float32 vectors (SB3's ``MultiInputPolicy`` takes
them as they are), for n models and K terrain clusters:

- ``competence`` (3 n): E (n), then V (n), then C (n) (C = latency / control period);
- ``competence_map`` (2 n K): E_k (n x K, row-major), then V_k (n x K);
- ``terrain_now`` (K): P(k | xi) at the robot; ``terrain_ahead`` (K): along the plan;
- ``vehicle`` (8): ``VEHICLE_FIELDS``, bounded by ``VEHICLE_LOW`` / ``VEHICLE_HIGH``;
- ``active_model`` (n): one-hot of the last action;
- ``image`` (H, W, 3) uint8, only with ``image_obs=True``;
- with the joint action's B budgets only: ``budget_cost`` (n B): C_ib, the nominal latency
  of model i planning at budget b over the control period (n x B, row-major), and
  ``active_budget`` (B): one-hot of the last budget.

``pack_competence`` and ``unpack_competence`` convert between the flat vectors and the
shaped estimates, ``unpack_budget_cost`` reads C_ib. Imports numpy and gymnasium only.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

#: Observation bound for errors, variances and costs; larger values are clipped.
OBS_CLIP = 10.0
#: Value of ``info["errors"][i]`` before model i has been scored in the episode.
UNSCORED = -1.0
#: Layout of the ``vehicle`` observation (units: m/s, rad, rad, rad/s, m, rad, 1, 1).
VEHICLE_FIELDS = (
    "speed_mps",
    "roll",
    "pitch",
    "yaw_rate",
    "cross_track_m",
    "heading_error",
    "progress_frac",
    "throttle_max",
)
#: Bounds of the ``vehicle`` observation, in ``VEHICLE_FIELDS`` order.
VEHICLE_LOW = np.array([-3.0, -np.pi, -np.pi, -10.0, -8.0, -np.pi, 0.0, 0.0], np.float32)
VEHICLE_HIGH = np.array([3.0, np.pi, np.pi, 10.0, 8.0, np.pi, 1.0, 1.0], np.float32)
for _bound in (VEHICLE_LOW, VEHICLE_HIGH):
    _bound.setflags(write=False)

#: The keys only a joint-action observation has (``observation_space`` with budgets).
BUDGET_KEYS = ("budget_cost", "active_budget")


def observation_space(
    n: int, k: int, image_shape: tuple[int, int] | None = None, budgets: int = 0
) -> spaces.Dict:
    """The ``Dict`` space for ``n`` models and ``k`` clusters (plus an (H, W, 3) image, and
    the budget keys for ``budgets`` > 0 joint-action budgets)."""
    obs = {
        "competence": spaces.Box(0.0, OBS_CLIP, (3 * n,), np.float32),
        "competence_map": spaces.Box(0.0, OBS_CLIP, (2 * n * k,), np.float32),
        "terrain_now": spaces.Box(0.0, 1.0, (k,), np.float32),
        "terrain_ahead": spaces.Box(0.0, 1.0, (k,), np.float32),
        "vehicle": spaces.Box(VEHICLE_LOW, VEHICLE_HIGH, dtype=np.float32),
        "active_model": spaces.Box(0.0, 1.0, (n,), np.float32),
    }
    if image_shape is not None:
        obs["image"] = spaces.Box(0, 255, (*image_shape, 3), np.uint8)
    if budgets:
        obs["budget_cost"] = spaces.Box(0.0, OBS_CLIP, (n * budgets,), np.float32)
        obs["active_budget"] = spaces.Box(0.0, 1.0, (budgets,), np.float32)
    return spaces.Dict(obs)


def pack_competence(
    E: np.ndarray, V: np.ndarray, C: np.ndarray, E_k: np.ndarray, V_k: np.ndarray
) -> dict[str, np.ndarray]:
    """{"competence" (3 n,), "competence_map" (2 n K,)} float32, clipped to [0, OBS_CLIP].

    Args:
        E, V, C: (n,) global competence, its variance, latency / control period.
        E_k, V_k: (n, K) per cluster.
    """
    # one array, split: few numpy calls, which are most of a log-replay env step;
    # minimum(maximum()) is np.clip without its dispatch overhead (NaN propagates in both)
    flat = np.concatenate([E, V, C, E_k, V_k], axis=None).astype(np.float32)
    np.minimum(np.maximum(flat, 0, out=flat), OBS_CLIP, out=flat)
    return {"competence": flat[: 3 * len(E)], "competence_map": flat[3 * len(E) :]}


def unpack_competence(obs: dict) -> tuple[np.ndarray, ...]:
    """E, V, C (n,) and E_k, V_k (n, K), float64, from an observation (no batch dims)."""
    comp = np.asarray(obs["competence"], dtype=np.float64)
    n = comp.shape[-1] // 3
    cmap = np.asarray(obs["competence_map"], dtype=np.float64)
    k = cmap.shape[-1] // (2 * n)
    return (
        comp[:n],
        comp[n : 2 * n],
        comp[2 * n :],
        cmap[: n * k].reshape(n, k),
        cmap[n * k :].reshape(n, k),
    )


def unpack_budget_cost(obs: dict) -> np.ndarray | None:
    """C_ib (n, B) float64 from a joint-action observation; None without budgets."""
    if "budget_cost" not in obs:
        return None
    n = np.asarray(obs["active_model"]).shape[-1]
    return np.asarray(obs["budget_cost"], dtype=np.float64).reshape(n, -1)


def vehicle_vector(**fields: float) -> np.ndarray:
    """The ``vehicle`` observation from its ``VEHICLE_FIELDS`` by name, clipped to bounds.

    Raises:
        ValueError: a field missing or unknown.
    """
    if set(fields) != set(VEHICLE_FIELDS):
        missing = sorted(set(VEHICLE_FIELDS) - set(fields))
        unknown = sorted(set(fields) - set(VEHICLE_FIELDS))
        raise ValueError(f"vehicle fields: missing {missing}, unknown {unknown}")
    v = np.array([fields[f] for f in VEHICLE_FIELDS], np.float32)
    return np.clip(v, VEHICLE_LOW, VEHICLE_HIGH)
