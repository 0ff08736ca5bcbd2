"""Selectors trained with stable-baselines3: ``ppo:PATH.zip`` and ``dqn:PATH.zip``.

Without a path, ``ppo`` loads the PPO selector shipped for ``ADOOffroadFast-v0``
(``ado_gym/policies/trained/ppo_fast.zip``, made by the command recorded in the
JSON next to it). The policy acts deterministically (the argmax action).
"""

from __future__ import annotations

import os
import zipfile

import numpy as np

TRAINED_DIR = os.path.join(os.path.dirname(__file__), "trained")
SHIPPED = {"ppo": os.path.join(TRAINED_DIR, "ppo_fast.zip"), "dqn": None}


class SB3Selector:
    """A saved SB3 policy as a selector.

    Args:
        algo: ``ppo`` or ``dqn``. path: the ``.zip`` written by ``ado-gym train-selector``;
            ``None`` takes the shipped one.
    """

    def __init__(self, algo: str, path: str | None = None) -> None:
        from stable_baselines3 import DQN, PPO

        path = path or SHIPPED[algo]
        if path is None:
            raise ValueError(
                f"no {algo} selector ships with ado-gym; train one with "
                f"`ado-gym train-selector --algo {algo} --out DIR` and use "
                f"`{algo}:DIR/model.zip`"
            )
        if not os.path.exists(path):
            raise ValueError(
                f"{algo} selector file {path} does not exist; train one with "
                f"`ado-gym train-selector --algo {algo} --out DIR`"
            )
        cls = PPO if algo == "ppo" else DQN
        try:
            self.model = cls.load(path, device="cpu")
        except (zipfile.BadZipFile, KeyError, ValueError, RuntimeError, EOFError) as exc:
            raise ValueError(
                f"{path} is not a readable {algo} model ({exc}); retrain it with "
                f"`ado-gym train-selector --algo {algo}`"
            ) from exc
        self.algo = algo
        self.path = path
        self.name = algo if path == SHIPPED[algo] else f"{algo}:{os.path.basename(path)}"

    def reset(self, seed: int | None = None) -> None:
        pass

    def check_space(self, observation_space) -> None:
        """Raise ValueError if the policy was trained on a different observation layout."""
        want = self.model.observation_space
        if set(want.spaces) != set(observation_space.spaces) or any(
            want[k].shape != observation_space[k].shape for k in want.spaces
        ):
            raise ValueError(
                f"{self.path} was trained on observations "
                f"{ {k: s.shape for k, s in want.spaces.items()} }, this env gives "
                f"{ {k: s.shape for k, s in observation_space.spaces.items()} }"
            )

    def select(self, obs: dict, info: dict) -> int:
        action, _ = self.model.predict(
            {k: np.asarray(obs[k]) for k in self.model.observation_space.spaces}, deterministic=True
        )
        return int(np.asarray(action).reshape(-1)[0])

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
