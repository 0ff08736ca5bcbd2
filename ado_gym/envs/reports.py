"""What ``ADOOffroadEnv`` reports: the observation, the step info, the episode's
Table I metrics and its driven path (a mixin of the env; the layout is ``envs.observation``'s)."""

from __future__ import annotations

import numpy as np

from ado_gym.dynamics.base import PITCH, ROLL, VX, WZ, YAW
from ado_gym.envs.episode_metrics import EpisodeRecord
from ado_gym.envs.observation import OBS_CLIP, UNSCORED, pack_competence, vehicle_vector
from ado_gym.orchestration.loop import cycle_arrays


class EnvReports:
    """``ADOOffroadEnv``'s ``_observation``, ``_info``, ``episode_metrics`` and
    ``driven_path``."""

    @property
    def driven_path(self) -> tuple[np.ndarray, np.ndarray]:
        """The path driven in this episode so far, as read-only copies ``(xy, models)``.

        ``xy`` (C + 1, 2) float64: the robot's x, y (m, world frame) at the reset and at
        the end of each of the C control cycles since; ``models`` (C,) int64: the model
        that acted in each cycle. (0, 2) and (0,) before the first reset.
        """
        xy = np.array(self._path_xy, dtype=np.float64).reshape(-1, 2)
        models = np.array(self._path_models, dtype=np.int64)
        xy.flags.writeable = models.flags.writeable = False
        return xy, models

    def _observation(self) -> dict:
        loop = self._loop
        comp = loop.competence
        e_k, v_k = comp.estimates()
        world = loop.world
        s = world.state()
        progress, cross, tangent = loop.update_track()
        heading_err = float(np.arctan2(np.sin(s[YAW] - tangent), np.cos(s[YAW] - tangent)))
        active = np.zeros(self.n, np.float32)
        active[self._active] = 1.0
        obs = {
            **pack_competence(comp.E, comp.V, comp.C, e_k, v_k),
            "terrain_now": np.clip(loop.perception.now(s[:2]), 0, 1).astype(np.float32),
            "terrain_ahead": np.clip(loop.p_future, 0, 1).astype(np.float32),
            "vehicle": vehicle_vector(
                speed_mps=s[VX],
                roll=s[ROLL],
                pitch=s[PITCH],
                yaw_rate=s[WZ],
                cross_track_m=cross,
                heading_error=heading_err,
                progress_frac=float(progress) / loop.path.length,
                throttle_max=self._throttle_max,
            ),
            "active_model": active,
        }
        if self.config.image_obs:
            obs["image"] = world.capture().rgb
        if self.budgets is not None:
            cost = np.array(self.latency.budget_s or np.zeros((len(self.budgets), self.n)))
            period = self._loop.sim.control_period
            obs["budget_cost"] = np.clip(cost.T.ravel() / period, 0, OBS_CLIP).astype(np.float32)
            obs["active_budget"] = np.zeros(len(self.budgets), np.float32)
            obs["active_budget"][self._budget] = 1.0
        return obs

    def _info(self, terms: dict, infos: list, outcome: str | None) -> dict:
        """What a step reports (no side effects)."""
        world = self._loop.world
        return {
            "errors": self._latest_errors.copy(),
            "active_model": self._active,
            "latency_ms": 1000 * (infos[-1].latency_s if infos else 0.0),
            "overhead_ms": 1000 * (float(np.mean([i.overhead_s for i in infos])) if infos else 0.0),
            "terrain_class": world.class_under_vehicle(),
            "success": outcome == "success",
            "outcome": outcome,
            "reward_terms": terms,
            "time_s": world.time,
            # per control cycle of this step, for logs: (d, 12) states at cycle start, (d, 2)
            # executed [throttle, steer]
            "cycle_states": (
                np.stack([i.cycle.state for i in infos]).astype(np.float32)
                if infos
                else np.zeros((0, 12), np.float32)
            ),
            "cycle_controls": (
                np.stack([i.cycle.control for i in infos]).astype(np.float32)
                if infos
                else np.zeros((0, 2), np.float32)
            ),
            "progress_m": float(self._last_progress),  # set by reset/step before this
            **({} if self.budgets is None else {"active_budget": self._budget}),
            # per control cycle: every model's error on its window, the schedule, the
            # overhead (``orchestration.loop.cycle_arrays``)
            **cycle_arrays(infos, self.n, self.k, UNSCORED),
        }

    def episode_metrics(self, outcome: str | None) -> dict:
        """The episode's Table I metrics so far, as ``info["episode_metrics"]`` reports them
        at the end (``outcome``: why it ended)."""
        ep = self._episode
        return EpisodeRecord(
            time_s=self._loop.world.time,
            errors=ep["errors"],
            cross_track_m=ep["cross_track"],
            outcome=outcome,
            episode_return=ep["return"],
            decisions=ep["steps"],
            inference_ms=ep["inference_ms"],
        ).metrics()
