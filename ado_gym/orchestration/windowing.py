"""Cut open-loop windows at the model step out of control-rate recordings.

Used by training (``training.windows``) and by counterfactual replay, so a
model is scored online exactly the way it was trained and evaluated: N + 1
states ``dt`` apart, linearly interpolated between recorded samples (yaw
unwrapped first), and N controls, each the exact time average of the
piecewise-constant executed commands over its model step.
"""

from __future__ import annotations

import numpy as np

from ado_gym.dynamics.base import YAW


def interpolate_windows(
    state_t: np.ndarray,
    states: np.ndarray,
    control_t: np.ndarray,
    controls: np.ndarray,
    starts: np.ndarray,
    window: int,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Windows starting at times ``starts``.

    Args:
        state_t: (T,) times of the recorded states, s, increasing. states: (T, 12).
        control_t: (T,) times at which each recorded command took effect, s; each holds
            until the next one (the last for one median period). controls: (T, 2).
        starts: (M,) window start times, s (start + window * dt must be recorded).
        window: N model steps. dt: model step, s.

    Returns:
        states (M, N + 1, 12) and controls (M, N, 2), float64.
    """
    q = starts[:, None] + dt * np.arange(window + 1)  # (M, N + 1)
    s = states.astype(np.float64).copy()
    s[:, YAW] = np.unwrap(s[:, YAW])
    out = np.stack([np.interp(q, state_t, s[:, c]) for c in range(s.shape[1])], axis=-1)
    out[..., YAW] = (out[..., YAW] + np.pi) % (2 * np.pi) - np.pi
    period = float(np.median(np.diff(control_t))) if len(control_t) > 1 else dt
    edges = np.concatenate([control_t, [control_t[-1] + period]])
    cum = np.concatenate(
        [np.zeros((1, controls.shape[1])), np.cumsum(controls * np.diff(edges)[:, None], axis=0)]
    )
    at = np.stack([np.interp(q, edges, cum[:, i]) for i in range(controls.shape[1])], axis=-1)
    return out, (at[:, 1:] - at[:, :-1]) / dt
