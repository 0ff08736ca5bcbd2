"""Batched MPPI in torch over any ``KinodynamicModel``.

Each call: shift the nominal control sequence by one control period (a
fractional number of model steps, by linear interpolation), sample K
perturbed sequences (Gaussian, optionally AR(1)-smoothed along the horizon,
clamped to the bounds; sample 0 is the nominal itself), roll them all out with
the model in one call, weight them by ``softmax(-(cost - min) / lambda)`` and
take the weighted mean as the new nominal. The first control is executed.
"""

from __future__ import annotations

import dataclasses
import math
import time

import torch

from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.numerics import cached_constants, drop_negligible
from ado_gym.planning.config import PRESETS, MPPIConfig

__all__ = ["MPPI", "PRESETS", "MPPIConfig", "PlanResult"]


@dataclasses.dataclass
class PlanResult:
    """What one MPPI iteration returns.

    Attributes:
        u0: (2,) first control to execute.
        nominal: (H, 2) new nominal control sequence.
        trajectory: (H + 1, 12) weighted-mean predicted trajectory.
        best_cost: lowest sampled cost. time_s: wall clock spent, s.
    """

    u0: torch.Tensor
    nominal: torch.Tensor
    trajectory: torch.Tensor
    best_cost: float
    time_s: float


class MPPI:
    """The planner; keeps the nominal sequence between calls (warm start).

    Args:
        config: MPPIConfig.
    """

    def __init__(self, config: MPPIConfig | None = None) -> None:
        self.config = config or MPPIConfig()
        c = self.config
        self.sigma = torch.tensor(c.sigma)
        self.u_min = torch.tensor(c.u_min)
        self.u_max = torch.tensor(c.u_max)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Zero the nominal sequence and reseed the noise generator."""
        c = self.config
        self.generator = torch.Generator().manual_seed(c.seed if seed is None else int(seed))
        self.nominal = torch.zeros(c.horizon, 2)

    def get_state(self) -> dict:
        """The warm start and the noise stream (copies): ``nominal`` (H, 2) and the
        generator's state (a uint8 tensor)."""
        return {"nominal": self.nominal.clone(), "generator": self.generator.get_state()}

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading: the next ``plan`` draws the same noise."""
        self.nominal = state["nominal"].clone()
        self.generator.set_state(state["generator"])

    def shift(self) -> None:
        """Advance the nominal by one control period (fractional steps, linear interpolation)."""
        lo, hi, frac, keep = _shift_weights(
            self.config.horizon, self.config.control_hz, self.config.model_dt
        )
        self.nominal = keep * self.nominal[lo] + frac * self.nominal[hi]

    def sample_noise(self) -> torch.Tensor:
        """(K, H, 2) perturbations; sample 0 is zero (the nominal is always evaluated)."""
        c = self.config
        white = torch.randn(c.samples, c.horizon, 2, generator=self.generator)
        if c.smoothing > 0:
            # AR(1) along the horizon: n_0 = w_0, n_k = a n_(k-1) + sqrt(1 - a^2) w_k.
            # Run it on an (H, K, 2) copy so each step's update is one contiguous in-place
            # op over K x 2 values instead of strided slices (same values, bit for bit).
            a = c.smoothing
            steps = white.transpose(0, 1).contiguous()
            steps[1:].mul_(math.sqrt(1 - a * a))
            rows, carry = steps.unbind(0), torch.empty(c.samples, 2)
            for prev, row in zip(rows[:-1], rows[1:], strict=True):
                # not add_(prev, alpha=a): that is one fused multiply-add, rounded once
                row.add_(torch.mul(prev, a, out=carry))
            white = steps.transpose(0, 1)
        noise = torch.mul(white, self.sigma, out=torch.empty(c.samples, c.horizon, 2))
        noise[0] = 0.0
        return noise

    def sample_controls(self, throttle_max: float = 1.0) -> torch.Tensor:
        """Shift the nominal one control period, then (K, H, 2) perturbed sequences clamped
        to the bounds, throttle also to ``throttle_max`` (the latency-scaled speed limit;
        a cap below ``u_min`` is ``u_min``, a NaN cap is no cap)."""
        self.shift()
        controls = self.sample_noise().add_(self.nominal)  # (K, H, 2), in place
        # per channel with float bounds: a (2,) bound tensor broadcast over the last
        # axis would run element by element (3x slower, same values)
        lo, hi = float(self.u_min[0]), float(self.u_max[0])
        if throttle_max < hi:  # (a NaN cap is no cap)
            hi = max(lo, throttle_max)  # below the lower bound: the lower bound
        controls[..., 0].clamp_(lo, hi)
        controls[..., 1].clamp_(float(self.u_min[1]), float(self.u_max[1]))
        return controls

    def start_states(self, state: torch.Tensor) -> torch.Tensor:
        """(K, 12) copies of ``state`` (12,), the rollouts' common start."""
        x0 = torch.as_tensor(state, dtype=torch.float32).reshape(1, 12)
        return x0.expand(self.config.samples, 12).contiguous()

    def update(
        self, controls: torch.Tensor, states: torch.Tensor, costs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, float]:
        """Softmax-weight the samples by cost; the weighted mean becomes the nominal.

        Args:
            controls: (K, H, 2). states: (K, H + 1, 12) their rollouts. costs: (K,).

        Returns:
            u0 (2,) to execute, the weighted-mean trajectory (H + 1, 12), the best cost.
        """
        c = self.config
        costs = torch.where(torch.isfinite(costs), costs, torch.full_like(costs, 1e9))
        best = costs.min()
        # without its subnormal weights, which are many times slower to multiply (numerics)
        weights = drop_negligible(
            softmax_weights(costs - best, c.temperature, c.ess_target * c.samples)
        )
        self.nominal = (weights[:, None, None] * controls).sum(0)
        trajectory = (weights @ states.reshape(c.samples, -1)).view(c.horizon + 1, 12)
        # every sample lies within the bounds, but their float32 weighted mean can overshoot
        # a saturated bound by one rounding step (1.0000001), which the actuators reject
        u0 = torch.maximum(torch.minimum(self.nominal[0], self.u_max), self.u_min)
        return u0, trajectory, float(best)

    @torch.inference_mode()
    def plan(
        self, state: torch.Tensor, model, terrain: TerrainMap, cost, *, throttle_max: float = 1.0
    ) -> PlanResult:
        """One MPPI iteration from ``state`` (12,) with ``model`` and ``cost``.

        Args:
            cost: callable (states (K, H + 1, 12), controls (K, H, 2)) -> (K,), e.g.
                ``PathCost.at(progress)``.
            throttle_max: cap on the sampled throttle for this call (the env's
                latency-scaled speed limit), in [u_min, u_max] to have an effect.
        """
        start = time.perf_counter()
        controls = self.sample_controls(throttle_max)
        states = model.rollout(self.start_states(state), controls, terrain)
        u0, trajectory, best = self.update(controls, states, cost(states, controls))
        return PlanResult(
            u0=u0,
            nominal=self.nominal.clone(),
            trajectory=trajectory,
            best_cost=best,
            time_s=time.perf_counter() - start,
        )


def softmax_weights(excess: torch.Tensor, temperature: float, ess: float) -> torch.Tensor:
    """(K,) softmax weights of costs above the best, ``excess`` (K,) >= 0, at the lowest
    temperature of ``temperature * 2^j`` (j = 0..12) whose effective sample size
    ``1 / sum(w^2)`` reaches ``ess`` samples (0: ``temperature`` as given)."""
    lam = float(temperature)
    weights = torch.softmax(-excess / lam, dim=0)
    for _ in range(12):
        if ess <= 0 or 1.0 / float(weights.square().sum()) >= ess:
            break
        lam *= 2.0
        weights = torch.softmax(-excess / lam, dim=0)
    return weights


@cached_constants(maxsize=8)
def _shift_weights(
    horizon: int, control_hz: float, model_dt: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``MPPI.shift``'s interpolation, step k of the new nominal = ``keep[k] * old[lo[k]] +
    frac[k] * old[hi[k]]``: indices (H,), weights (H, 1). Constant per planner; cached."""
    t = torch.arange(horizon, dtype=torch.float32) + 1.0 / (control_hz * model_dt)
    lo = t.floor().long().clamp(max=horizon - 1)
    hi = (lo + 1).clamp(max=horizon - 1)
    frac = (t - t.floor())[:, None]
    return lo, hi, frac, 1 - frac
