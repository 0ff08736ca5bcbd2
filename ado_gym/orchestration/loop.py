"""The orchestrated control cycle: perception, planning, actuation, replay, competence.

This is the one loop of the benchmark (docs: Architecture, the control cycle). The Gymnasium env
calls ``control_cycle`` ``decision_every`` times per step with the agent's
model; ``ado-gym drive`` calls it with a selector's model. One cycle:

1. camera frame (at ``camera_hz``) -> perception -> P(k | xi) now, semantic map;
2. MPPI with the chosen model; the command acts after the model's latency;
3. the executed (state, command, P(k | xi)) goes into the history;
4. counterfactual replay scores the active model (and the inactive ones due)
   on the latest window -> competence map. With ``defer=True`` the replays of
   several cycles wait for ``flush()`` and run as one batch per model; the
   competence map then receives the same updates in the same order, only later
   (the env flushes at the end of each decision, before anyone reads the map);
   with ``counterfactuals=True`` every other model is replayed on the same windows
   too, for the logs only (the competence map and the charged overhead still follow
   the schedule, so the episode is the same);
5. P(k | xi_future) is sampled along the plan's predicted trajectory over the
   span of one error window (N model steps): the stretch the next scores are about.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ado_gym.config import ResidualConfig
from ado_gym.errors import AdoGymError
from ado_gym.orchestration.competence import CompetenceMap
from ado_gym.orchestration.counterfactual import CounterfactualReplay
from ado_gym.orchestration.history import History
from ado_gym.orchestration.latency import LatencyModel
from ado_gym.planning.closed_loop import ClosedLoop, Cycle, Track


@dataclasses.dataclass
class CycleInfo:
    """One orchestrated cycle.

    Attributes:
        cycle: the planner/world cycle. model: model index used.
        errors: {model index: e_i} scored this cycle (may be empty; filled by
            ``OrchestratedLoop.flush`` when the cycle's replays were deferred).
        p_now: (K,) responsibilities at the robot. p_future: (K,) along the plan.
        latency_s: planning latency acting on the robot.
        overhead_s: ADO's perception + counterfactual replay cost this cycle, charged by
            the latency model (deterministic unless latency is ``measured``).
        overhead_wall_s: the wall time they actually took (a deferred cycle gets an even
            share of its batch's replay time).
        replayed: model indices replayed for this cycle's window (empty before the
            history holds a full window). frames: camera frames processed (0 or 1).
        counterfactual: {model index: e_i} of every model on this cycle's window with
            ``counterfactuals=True`` (else the replayed ones), after ``flush``.
        p_start: (K,) P(k | xi) at the window start, the weights of the competence
            update (None while the cycle has no window).
    """

    cycle: Cycle
    model: int
    errors: dict
    p_now: np.ndarray
    p_future: np.ndarray
    latency_s: float
    overhead_s: float
    overhead_wall_s: float
    replayed: tuple = ()
    frames: int = 0
    counterfactual: dict = dataclasses.field(default_factory=dict)
    p_start: np.ndarray | None = None


def cycle_arrays(infos: list[CycleInfo], n: int, k: int, unscored: float) -> dict[str, np.ndarray]:
    """Per control cycle of ``infos`` (d cycles, flushed), for logs and datasets.

    Missing values are sentinels, not NaN, so that equal episodes give equal infos
    (Gymnasium's determinism check compares them; NaN != NaN).

    Returns:
        ``cycle_errors`` (d, n) float64: each model's residual error e on the cycle's
        window (``CycleInfo.counterfactual``; ``unscored`` where not replayed or no
        window yet; errors are >= 0),
        ``cycle_replayed`` (d, n) bool: the models the schedule replayed (what the
        competence map and the overhead count), ``cycle_p_start`` (d, K) float64:
        P(k | xi) at the window start (all 0 without a window), ``cycle_overhead_ms``
        (d,): the charged overhead.
    """
    errors = np.full((len(infos), n), float(unscored))
    replayed = np.zeros((len(infos), n), bool)
    p_start = np.zeros((len(infos), k))
    for j, info in enumerate(infos):
        for i, e in info.counterfactual.items():
            errors[j, i] = e
        replayed[j, list(info.replayed)] = True
        if info.p_start is not None:
            p_start[j] = info.p_start
    return {
        "cycle_errors": errors,
        "cycle_replayed": replayed,
        "cycle_p_start": p_start,
        "cycle_overhead_ms": np.array([1000 * i.overhead_s for i in infos], np.float64),
    }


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
        counterfactuals: also replay every model that is not due on each window, for
            ``CycleInfo.counterfactual`` (what a log-replay of another choice needs); it
            changes neither the competence map nor the charged overhead.
    """

    #: Deferred cycles at most; more flush first (the history keeps their windows).
    MAX_PENDING = 32

    def __init__(
        self,
        loop: ClosedLoop,
        perception,
        latency: LatencyModel,
        residual: ResidualConfig | None = None,
        eta: float = 0.05,
        inactive_every: int = 5,
        camera_hz: float = 10.0,
        use_camera: bool = True,
        counterfactuals: bool = False,
        lookahead: int | None = None,
    ) -> None:
        self.loop = loop
        self.counterfactuals = bool(counterfactuals)
        self.perception = perception
        self.latency = latency
        self.model_names = tuple(m.name for m in loop.library)
        self.k = int(perception.k)
        self.replay = CounterfactualReplay(
            loop.library, residual, loop.planner.config.model_dt, inactive_every
        )
        #: Model steps of the plan whose terrain is P(k | xi_future); default the window N.
        self.lookahead = (residual or ResidualConfig()).window if lookahead is None else lookahead
        period = loop.sim.control_period
        span = self.replay.span_s
        # one window plus margin, plus the cycles whose replays may wait for flush()
        self.history = History(int(np.ceil(span / period)) + 8 + self.MAX_PENDING, self.k)
        self._pending: list[tuple[CycleInfo, float]] = []
        self.eta = eta
        self.camera_every = max(1, int(round(loop.sim.control_hz / camera_hz)))
        self.use_camera = use_camera
        self.competence = CompetenceMap(self.model_names, self.k, eta)
        self.cycles = 0
        self.p_future = np.full(self.k, 1.0 / self.k)

    # -- the parts of the closed loop, for the env and the tools --------------------------

    @property
    def world(self):
        """The ``sim.World`` being driven."""
        return self.loop.world

    @property
    def planner(self):
        """The ``planning.MPPI`` (or ``BudgetedMPPI``) planner."""
        return self.loop.planner

    @property
    def sim(self):
        """The world's ``SimConfig`` (``control_period``, s)."""
        return self.loop.sim

    @property
    def course(self):
        """The course of the current episode."""
        return self.loop.course

    @property
    def path(self):
        """The course's ``ReferencePath`` (``length``, m)."""
        return self.loop.path

    def update_track(self) -> Track:
        """Move the tracked progress to the vehicle and return where it is along the path
        (``ClosedLoop.update_track``)."""
        return self.loop.update_track()

    def reached_goal(self, state: np.ndarray | None = None) -> bool:
        """Whether the robot is within the goal radius: ``ClosedLoop.reached_goal``."""
        return self.loop.reached_goal(state)

    # -- the cycle --------------------------------------------------------------------------

    def reset(
        self,
        seed: int = 0,
        course=None,
        prior: CompetenceMap | None = None,
        pose: tuple[float, float, float] | None = None,
    ) -> np.ndarray:
        """New episode; ``prior`` starts the competence map from a saved one (Table II): its
        estimates, learned on from here at this loop's eta; ``pose`` (x, y, yaw) replaces
        the course's start pose."""
        state = self.loop.reset(seed, course=course, pose=pose)
        self.perception.reset(self.loop.course.extent, course=self.loop.course)
        self.history.clear()
        self._pending.clear()
        self.competence = (
            prior.copy(eta=self.eta)
            if prior is not None
            else CompetenceMap(self.model_names, self.k, self.eta)
        )
        for i in range(len(self.model_names)):  # what each model is expected to cost
            self.competence.update_cost(i, self.latency.nominal(i) / self.loop.sim.control_period)
        self.cycles = 0
        self.p_future = self.perception.ahead(state[None, :2])
        return state

    def get_state(self) -> dict:
        """Everything the next cycles depend on, world included (``World.get_state``):
        the closed loop, perception, history, competence map, cycle count and
        P(k | xi_future). Taken between decisions: no replay may be pending.

        Raises:
            AdoGymError: replays are pending (call ``flush()`` first).
        """
        if self._pending:
            raise AdoGymError("replays are pending: call flush() before taking the state")
        return {
            "world": self.loop.world.get_state(),
            "loop": self.loop.get_state(),
            "perception": self.perception.get_state(),
            "history": self.history.get_state(),
            "competence": self.competence.copy(),
            "cycles": self.cycles,
            "p_future": self.p_future.copy(),
        }

    def set_state(self, state: dict, world: bool = True) -> None:
        """Back to a ``get_state`` reading of this episode; ``world=False`` leaves the
        world alone (it was restored another way)."""
        if world:
            self.loop.world.set_state(state["world"])
        self.loop.set_state(state["loop"])
        self.perception.set_state(state["perception"])
        self.history.set_state(state["history"])
        self.competence = state["competence"].copy()
        self.cycles = state["cycles"]
        self.p_future = state["p_future"].copy()
        self._pending.clear()

    def control_cycle(
        self,
        model: int,
        defer: bool = False,
        budget: int | None = None,
        throttle_max: float = 1.0,
    ) -> CycleInfo:
        """Run one control cycle with model index ``model``.

        Args:
            defer: leave this cycle's counterfactual replays for ``flush()`` (its
                ``errors`` stay empty until then); False replays now.
            budget: MPPI budget index (the joint action; the loop's planner must have
                budgets); its latency is the latency model's for (model, budget).
            throttle_max: cap on the planned throttle (the env's latency-scaled speed
                limit; ``ClosedLoop.cycle``).
        """
        world = self.loop.world
        perception_s = 0.0
        frames = 0
        if self.use_camera and self.cycles % self.camera_every == 0:
            start = time.perf_counter()
            self.perception.update(world.capture())
            perception_s = time.perf_counter() - start
            frames = 1
        state = world.state()
        p_now = self.perception.now(state[:2])
        cycle = self.loop.cycle(
            model,
            latency=lambda i, measured: self.latency.of(i, measured, budget),
            budget=budget,
            throttle_max=throttle_max,
        )
        latency = cycle.latency_s
        t_start = world.time - cycle.duration_s
        self.history.record(t_start, cycle.state, t_start + latency, cycle.control, p_now)
        self.competence.update_cost(model, latency / self.loop.sim.control_period)
        replayed = (
            tuple(self.replay.due(model, self.cycles)) if self.replay.ready(self.history) else ()
        )
        # by default the next N model steps of the plan, not all H: E_k is learned on N-step
        # windows, and the far end of the plan is where the model in use matters least
        self.p_future = self.perception.ahead(
            cycle.plan.trajectory[: self.lookahead + 1, :2].numpy()
        )
        self.cycles += 1
        info = CycleInfo(
            cycle=cycle,
            model=model,
            errors={},
            p_now=p_now,
            p_future=self.p_future,
            latency_s=latency,
            overhead_s=self.latency.overhead(frames, list(replayed), perception_s),
            overhead_wall_s=perception_s,
            replayed=replayed,
            frames=frames,
        )
        if replayed:
            self._pending.append((info, t_start))
        if not defer or len(self._pending) >= self.MAX_PENDING:
            self.flush()
        return info

    def flush(self) -> None:
        """Run the deferred replays (one batch per model) and fold their errors into the
        competence map in cycle order; fills each deferred ``CycleInfo.errors``."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        results = self.replay.evaluate_many(
            self.history, [(t_end, info.replayed) for info, t_end in pending], self.loop.terrain
        )
        share = self.replay.last_time_s / len(pending)  # wall time, split evenly
        for (info, _), (errors, p_start) in zip(pending, results, strict=True):
            info.errors = errors
            info.counterfactual = dict(errors)
            info.p_start = p_start
            for i, e in errors.items():
                self.competence.update_error(i, e, p_start)
            info.overhead_wall_s += share
            info.overhead_s = self.latency.overhead(
                info.frames, list(info.replayed), info.overhead_wall_s
            )
        if self.counterfactuals:
            self._replay_the_rest(pending)

    def _replay_the_rest(self, pending: list) -> None:
        """Every model not replayed on a pending window, into ``CycleInfo.counterfactual``.

        A batch of its own after the scheduled one, so the scheduled errors (and with
        them the episode) are bit for bit those of a run without it.
        """
        n = len(self.model_names)
        requests = [
            (t_end, [i for i in range(n) if i not in info.replayed]) for info, t_end in pending
        ]
        if not any(models for _, models in requests):
            return
        results = self.replay.evaluate_many(self.history, requests, self.loop.terrain)
        for (info, _), (errors, _) in zip(pending, results, strict=True):
            info.counterfactual.update(errors)
