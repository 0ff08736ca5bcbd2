"""A model and a selector defined outside the package, and models that break the protocol.

The tests name them by entry point, ``tests.plugins.my_plugins:ScaledBicycle``, as a user
names their own (the repository root is on ``sys.path`` under pytest and, through
``PYTHONPATH``, in the ``ado-gym`` subprocesses of the tests).
"""

from __future__ import annotations

import numpy as np

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.m1_bicycle import BicycleSE3


class ScaledBicycle:
    """M1 at a fraction of the commanded speed: a cheap, valid fourth model."""

    description = "M1 with the commanded speed scaled by a constant factor"
    latency_ms = 3.5

    def __init__(self, factor: float = 0.8, name: str = "T4") -> None:
        self.name = name
        self.config = DynamicsConfig()
        self.factor = float(factor)
        self.bicycle = BicycleSE3(self.config)

    def rollout(self, x0, controls, terrain):
        scaled = controls.clone()
        scaled[..., 0] *= self.factor
        return self.bicycle.rollout(x0, scaled, terrain)


def scaled_bicycle_factory(factor: float = 0.5):
    """A factory entry point (not a class) that returns a model."""
    return ScaledBicycle(factor, name="T5")


class _Broken(ScaledBicycle):
    def __init__(self) -> None:
        super().__init__(name=type(self).__name__)


class WrongShape(_Broken):
    def rollout(self, x0, controls, terrain):
        return super().rollout(x0, controls, terrain)[:, 1:]


class Float64(_Broken):
    def rollout(self, x0, controls, terrain):
        return super().rollout(x0, controls, terrain).double()


class MakesNaN(_Broken):
    def rollout(self, x0, controls, terrain):
        out = super().rollout(x0, controls, terrain).clone()
        out[0, -1, 0] = float("nan")
        return out


class LosesX0(_Broken):
    def rollout(self, x0, controls, terrain):
        out = super().rollout(x0, controls, terrain).clone()
        out[:, 0, 0] += 0.01
        return out


class ChangesControls(_Broken):
    def rollout(self, x0, controls, terrain):
        controls.mul_(0.5)
        return super().rollout(x0, controls, terrain)


class ReadsClasses(_Broken):
    """Reads the semantic layer without declaring ``reads_terrain``."""

    def rollout(self, x0, controls, terrain):
        terrain.semantic(x0[:, :2])
        return super().rollout(x0, controls, terrain)


class ReturnsArray(_Broken):
    def rollout(self, x0, controls, terrain):
        return super().rollout(x0, controls, terrain).numpy()


class NoLatency(_Broken):
    latency_ms = None


class NoStep(_Broken):
    def __init__(self) -> None:
        super().__init__()
        self.config = None


NOT_A_FACTORY = 3


class CycleSelector:
    """Plays the models in turn, ``every`` decisions each; on a joint-action env, at
    budget ``budget`` when given (else the env's reference budget)."""

    def __init__(self, every: int = 2, budget: int | None = None) -> None:
        self.every, self.budget = int(every), budget
        self.name = f"cycle:every={every}"
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.t = 0

    def select(self, obs: dict, info: dict):
        n = len(obs["active_model"])
        model = (self.t // self.every) % n
        self.t += 1
        if self.budget is not None and "active_budget" in obs:
            return np.array([model, self.budget])
        return model

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass


class NoSelect:
    """Breaks the ``Selector`` protocol: no ``select``."""

    name = "no-select"

    def reset(self, seed=None) -> None:
        pass

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass


class OutOfRange(CycleSelector):
    """Chooses a model index the library does not have."""

    def select(self, obs: dict, info: dict):
        return len(obs["active_model"])


class MirroredBicycle(ScaledBicycle):
    """M1 that believes the steering is wired backwards: a plan made with it steers the
    other way from M1's, so the executed controls show which of the two planned."""

    description = "M1 with the steering command negated"

    def __init__(self, name: str = "T6") -> None:
        super().__init__(1.0, name)

    def rollout(self, x0, controls, terrain):
        mirrored = controls.clone()
        mirrored[..., 1] *= -1.0
        return self.bicycle.rollout(x0, mirrored, terrain)


class RecordingBicycle(ScaledBicycle):
    """M1 that records the (K, H) of every batch of control sequences it is asked to roll
    out (``shapes``): MPPI's plans come as (samples, horizon)."""

    description = "M1 that records the size of every rollout"

    def __init__(self, name: str = "T7") -> None:
        super().__init__(1.0, name)
        self.shapes: list[tuple[int, int]] = []

    def rollout(self, x0, controls, terrain):
        self.shapes.append((int(controls.shape[0]), int(controls.shape[1])))
        return super().rollout(x0, controls, terrain)
