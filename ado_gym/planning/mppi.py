"""Batched MPPI in torch over any ``KinodynamicModel``.

Each call: shift the nominal control sequence by one control period (a
fractional number of model steps, by linear interpolation), sample K
perturbed sequences (Gaussian, optionally AR(1)-smoothed along the horizon,
clamped to the bounds; sample 0 is the nominal itself), roll them all out with
the model in one call, weight them by ``softmax(-(cost - min) / lambda)`` and
take the weighted mean as the new nominal. The first control is executed.

The planner runs on ``MPPIConfig.device``: its generator, noise, nominal and weights live
there, and so must the model and the cost it is given (``ClosedLoop`` moves them). ``plan``
takes the state from the simulator on the CPU and returns its result on the CPU.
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
        config: MPPIConfig; its ``device`` is where every tensor of the planner lives.
    """

    def __init__(self, config: MPPIConfig | None = None) -> None:
        self.config = config or MPPIConfig()
        c = self.config
        self.device = torch.device(c.device)
        self.sigma = torch.tensor(c.sigma, device=self.device)
        self.u_min = torch.tensor(c.u_min, device=self.device)
        self.u_max = torch.tensor(c.u_max, device=self.device)
        # the float32 bounds as Python floats, for the per-channel clamps (read here once,
        # not from the device tensors on every call)
        lo = torch.tensor(c.u_min, device="cpu").tolist()
        hi = torch.tensor(c.u_max, device="cpu").tolist()
        self._bounds = tuple(zip(lo, hi, strict=True))
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Zero the nominal sequence and reseed the noise generator (on the planner's device:
        CUDA's random stream differs from the CPU's for the same seed)."""
        c = self.config
        self.generator = torch.Generator(device=self.device).manual_seed(
            c.seed if seed is None else int(seed)
        )
        self.nominal = torch.zeros(c.horizon, 2, device=self.device)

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
            self.config.horizon, self.config.control_hz, self.config.model_dt, device=self.device
        )
        self.nominal = keep * self.nominal[lo] + frac * self.nominal[hi]

    def sample_noise(self) -> torch.Tensor:
        """(K, H, 2) perturbations; sample 0 is zero (the nominal is always evaluated)."""
        c = self.config
        dev = self.device
        white = torch.randn(c.samples, c.horizon, 2, generator=self.generator, device=dev)
        if c.smoothing > 0:
            # AR(1) along the horizon: n_0 = w_0, n_k = a n_(k-1) + sqrt(1 - a^2) w_k.
            # Run it on an (H, K, 2) copy so each step's update is one contiguous in-place
            # op over K x 2 values instead of strided slices (same values, bit for bit).
            a = c.smoothing
            steps = white.transpose(0, 1).contiguous()
            steps[1:].mul_(math.sqrt(1 - a * a))
            rows, carry = steps.unbind(0), torch.empty(c.samples, 2, device=dev)
            for prev, row in zip(rows[:-1], rows[1:], strict=True):
                # not add_(prev, alpha=a): that is one fused multiply-add, rounded once
                row.add_(torch.mul(prev, a, out=carry))
            white = steps.transpose(0, 1)
        noise = torch.mul(white, self.sigma, out=torch.empty(c.samples, c.horizon, 2, device=dev))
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
        (lo, hi), steer = self._bounds
        if throttle_max < hi:  # (a NaN cap is no cap)
            hi = max(lo, throttle_max)  # below the lower bound: the lower bound
        controls[..., 0].clamp_(lo, hi)
        controls[..., 1].clamp_(*steer)
        return controls

    def start_states(self, state: torch.Tensor) -> torch.Tensor:
        """(K, 12) copies of ``state`` (12,), the rollouts' common start, on the planner's
        device (the one host-to-device copy of a call when ``state`` is on the CPU)."""
        x0 = torch.as_tensor(state, dtype=torch.float32, device=self.device).reshape(1, 12)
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
        u0, trajectory, best = self._update(controls, states, costs)
        return u0, trajectory, float(best)

    def _update(
        self, controls: torch.Tensor, states: torch.Tensor, costs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``update`` with the best cost as a 0-d tensor on the planner's device."""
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
        return u0, trajectory, best

    @torch.inference_mode()
    def plan(
        self, state: torch.Tensor, model, terrain: TerrainMap, cost, *, throttle_max: float = 1.0
    ) -> PlanResult:
        """One MPPI iteration from ``state`` (12,) with ``model`` and ``cost``.

        Args:
            state: (12,) on any device (the simulator's, on the CPU).
            model, terrain, cost: on the planner's device (``ClosedLoop`` moves them).
            cost: callable (states (K, H + 1, 12), controls (K, H, 2)) -> (K,), e.g.
                ``PathCost.at(progress)``.
            throttle_max: cap on the sampled throttle for this call (the env's
                latency-scaled speed limit), in [u_min, u_max] to have an effect.

        Returns:
            the result with its tensors on the CPU. Off the CPU a call makes one
            host-to-device copy (the state) and one device-to-host copy (the result, which
            also waits for the device, so ``time_s`` is the call's whole time).
        """
        start = time.perf_counter()
        controls = self.sample_controls(throttle_max)
        states = model.rollout(self.start_states(state), controls, terrain)
        u0, trajectory, best = self._update(controls, states, cost(states, controls))
        nominal = self.nominal.clone()
        if self.device.type != "cpu":
            u0, nominal, trajectory, best = _to_host(u0, nominal, trajectory, best)
        return PlanResult(
            u0=u0,
            nominal=nominal,
            trajectory=trajectory,
            best_cost=float(best),
            time_s=time.perf_counter() - start,
        )


def softmax_weights(excess: torch.Tensor, temperature: float, ess: float) -> torch.Tensor:
    """(K,) softmax weights of costs above the best, ``excess`` (K,) >= 0, at the lowest
    temperature of ``temperature * 2^j`` (j = 0..12) whose effective sample size
    ``1 / sum(w^2)`` reaches ``ess`` samples (0: ``temperature`` as given).

    On the CPU the temperatures are tried one after the other; elsewhere all at once
    (``_softmax_weights_at_once``), which reads nothing back from the device."""
    if excess.device.type != "cpu" and ess > 0:
        return _softmax_weights_at_once(excess, temperature, ess)
    lam = float(temperature)
    weights = torch.softmax(-excess / lam, dim=0)
    for _ in range(12):
        if ess <= 0 or 1.0 / float(weights.square().sum()) >= ess:
            break
        lam *= 2.0
        weights = torch.softmax(-excess / lam, dim=0)
    return weights


def _softmax_weights_at_once(excess: torch.Tensor, temperature: float, ess: float) -> torch.Tensor:
    """``softmax_weights`` (with ``ess`` > 0) from the softmaxes at all 13 temperatures,
    computed together: the first that reaches ``ess``, else the last. About 13 times the
    arithmetic of one softmax over K, and no device-to-host read to choose."""
    doublings = torch.arange(13, dtype=excess.dtype, device=excess.device)
    lams = (float(temperature) * torch.exp2(doublings))[:, None]  # exact: powers of two
    weights = torch.softmax(-excess[None] / lams, dim=1)  # (13, K)
    reached = torch.reciprocal(weights.square().sum(1)) >= ess
    reached[-1] = True  # at most 12 doublings
    first = reached.to(torch.uint8).argmax()  # argmax returns the first maximum
    return weights.index_select(0, first.reshape(1))[0]


def _to_host(*tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """``tensors`` (float32, one device) on the CPU, in their shapes, with one copy."""
    packed = torch.cat([t.reshape(-1) for t in tensors]).cpu()
    parts = packed.split([t.numel() for t in tensors])
    return tuple(p.view(t.shape) for p, t in zip(parts, tensors, strict=True))


@cached_constants(maxsize=8)
def _shift_weights(
    horizon: int, control_hz: float, model_dt: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``MPPI.shift``'s interpolation, step k of the new nominal = ``keep[k] * old[lo[k]] +
    frac[k] * old[hi[k]]``: indices (H,), weights (H, 1). Constant per planner; cached per
    device (``device=``)."""
    t = torch.arange(horizon, dtype=torch.float32) + 1.0 / (control_hz * model_dt)
    lo = t.floor().long().clamp(max=horizon - 1)
    hi = (lo + 1).clamp(max=horizon - 1)
    frac = (t - t.floor())[:, None]
    return lo, hi, frac, 1 - frac
