"""The orchestrated control cycle: perception, planning, actuation, replay, competence.

This is the one loop of the benchmark (DESIGN.md section 3). The Gymnasium env
calls ``control_cycle`` ``decision_every`` times per step with the agent's
model; ``ado-gym drive`` calls it with a selector's model. One cycle:

1. camera frame (at ``camera_hz``) -> perception -> P(k | xi) now, semantic map;
2. MPPI with the chosen model; the command acts after the model's latency;
3. the executed (state, command, P(k | xi)) goes into the history;
4. counterfactual replay scores the active model (and the inactive ones due)
   on the latest window -> competence map;
5. P(k | xi_future) is sampled along the plan's predicted trajectory over the
   span of one error window (N model steps): the stretch the next scores are about.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ado_gym.config import ResidualConfig
from ado_gym.orchestration.competence import CompetenceMap
from ado_gym.orchestration.counterfactual import CounterfactualReplay
from ado_gym.orchestration.history import History
from ado_gym.orchestration.latency import LatencyModel
from ado_gym.planning.closed_loop import ClosedLoop, Cycle


@dataclasses.dataclass
class CycleInfo:
    """One orchestrated cycle.

    Attributes:
        cycle: the planner/world cycle. model: model index used.
        errors: {model index: e_i} scored this cycle (may be empty).
        p_now: (K,) responsibilities at the robot. p_future: (K,) along the plan.
        latency_s: planning latency acting on the robot.
        overhead_s: ADO's perception + counterfactual replay cost this cycle, charged by
            the latency model (deterministic unless latency is ``measured``).
        overhead_wall_s: the wall time they actually took.
    """

    cycle: Cycle
    model: int
    errors: dict
    p_now: np.ndarray
    p_future: np.ndarray
    latency_s: float
    overhead_s: float
    overhead_wall_s: float


class OrchestratedLoop:
    """``ClosedLoop`` plus everything ADO needs to score the library online.

    Args:
        loop: the planner/world loop.
        perception: a ``perception.Perception`` or ``PrivilegedPerception``.
        latency: the latency model.
        residual: window N and discount lambda of the residual error.
        eta: competence learning rate.
        inactive_every: cycles between replays of an inactive model.
        camera_hz: perception rate, Hz.
        use_camera: capture frames for perception (False for the privileged reader, which
            ignores them: a render costs several ms).
    """

    def __init__(self, loop: ClosedLoop, perception, latency: LatencyModel,
                 residual: ResidualConfig | None = None, eta: float = 0.05,
                 inactive_every: int = 5, camera_hz: float = 10.0,
                 use_camera: bool = True) -> None:
        self.loop = loop
        self.perception = perception
        self.latency = latency
        self.model_names = tuple(m.name for m in loop.library)
        self.k = int(perception.k)
        self.replay = CounterfactualReplay(loop.library, residual, loop.planner.config.model_dt,
                                           inactive_every)
        self.lookahead = (residual or ResidualConfig()).window
        period = loop.sim.control_period
        span = self.replay.span_s
        self.history = History(int(np.ceil(span / period)) + 8, self.k)
        self.eta = eta
        self.camera_every = max(1, int(round(loop.sim.control_hz / camera_hz)))
        self.use_camera = use_camera
        self.competence = CompetenceMap(self.model_names, self.k, eta)
        self.cycles = 0
        self.p_future = np.full(self.k, 1.0 / self.k)

    def reset(self, seed: int = 0, course=None, prior: CompetenceMap | None = None) -> np.ndarray:
        """New episode; ``prior`` starts the competence map from a saved one (Table II)."""
        state = self.loop.reset(seed, course=course)
        self.perception.reset(self.loop.course.extent, course=self.loop.course)
        self.history.clear()
        self.competence = (prior.copy() if prior is not None
                           else CompetenceMap(self.model_names, self.k, self.eta))
        for i in range(len(self.model_names)):  # what each model is expected to cost
            self.competence.update_cost(i, self.latency.nominal(i) / self.loop.sim.control_period)
        self.cycles = 0
        self.p_future = self.perception.ahead(state[None, :2])
        return state

    def control_cycle(self, model: int) -> CycleInfo:
        """Run one control cycle with model index ``model``."""
        world = self.loop.world
        overhead = 0.0
        frames = 0
        if self.use_camera and self.cycles % self.camera_every == 0:
            start = time.perf_counter()
            self.perception.update(world.capture())
            overhead += time.perf_counter() - start
            frames = 1
        state = world.state()
        p_now = self.perception.now(state[:2])
        cycle = self.loop.cycle(model, latency=self.latency.of)
        latency = cycle.latency_s
        t_start = world.time - cycle.duration_s
        self.history.record(t_start, cycle.state, t_start + latency, cycle.control, p_now)
        self.competence.update_cost(model, latency / self.loop.sim.control_period)
        due = self.replay.due(model, self.cycles)
        errors, p_start = self.replay.evaluate(self.history, due, self.loop.terrain)
        overhead += self.replay.last_time_s
        for i, e in errors.items():
            self.competence.update_error(i, e, p_start)
        # the next N model steps of the plan, not all H: E_k is learned on N-step windows,
        # and the far end of the plan is where the model in use matters least
        self.p_future = self.perception.ahead(
            cycle.plan.trajectory[: self.lookahead + 1, :2].numpy())
        self.cycles += 1
        return CycleInfo(cycle=cycle, model=model, errors=errors, p_now=p_now,
                         p_future=self.p_future, latency_s=latency,
                         overhead_s=self.latency.overhead(frames, list(errors), overhead),
                         overhead_wall_s=overhead)
