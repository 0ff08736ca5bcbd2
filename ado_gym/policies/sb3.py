"""Selectors trained with stable-baselines3: ``ppo:PATH.zip`` and ``dqn:PATH.zip``.

Without a path, ``ppo`` loads the shipped PPO selector
(``ado_gym/policies/trained/ppo_replay.zip``: of five seeds trained on the v1 log-replay
env, the one with the highest validation return, by the commands and the rule recorded
in the JSON next to it). The policy acts deterministically (the argmax action).

Policy files are read without unpickling (``policies.policy_file``): a file made by
``ado-gym train-selector`` or ``policy_file.export`` carries a JSON description and
plain weights, and nothing in it can run code. Any other SB3 ``.zip`` (checkpoints,
files from older versions or other tools) can only be read by SB3's ``load``, which
unpickles parts of the file and so runs whatever code its author put there; it is
refused unless you trust the file: ``ppo:path=FILE,trust=1``, or the environment
variable ``ADO_GYM_TRUST_PICKLE=1``.
"""

from __future__ import annotations

import os
import zipfile

import numpy as np

from ado_gym.artifacts import require_file
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.policies import policy_file

TRAINED_DIR = os.path.join(os.path.dirname(__file__), "trained")
SHIPPED = {"ppo": os.path.join(TRAINED_DIR, "ppo_replay.zip"), "dqn": None}
#: Environment variable that trusts every policy file (lets SB3 unpickle them).
TRUST_ENV = "ADO_GYM_TRUST_PICKLE"


def _trusted(trust) -> bool:
    if trust not in (0, 1, True, False):
        raise ConfigError(f"selector parameter trust must be 0 or 1, got {trust!r}")
    return bool(trust) or os.environ.get(TRUST_ENV, "") == "1"


class SB3Selector:
    """A saved SB3 policy as a selector.

    Args:
        algo: ``ppo`` or ``dqn``. path: the ``.zip`` written by ``ado-gym train-selector``;
            ``None`` takes the shipped one.
        trust: 1 lets SB3 unpickle a file without a description (runs code from it).

    Raises:
        ArtifactError: the file is missing, corrupt, of the other algorithm, or would
            need unpickling and is not trusted.
    """

    def __init__(self, algo: str, path: str | None = None, trust: int = 0) -> None:
        trusted = _trusted(trust)
        path = path or SHIPPED[algo]
        fix = policy_file.rebuild_hint(algo)
        if path is None:
            raise ArtifactError(
                f"no {algo} selector ships with ado-gym; train one with "
                f"`ado-gym train-selector --algo {algo} --out DIR` and use "
                f"`{algo}:DIR/model.zip`"
            )
        path = require_file(str(path), f"{algo} selector file", fix)
        if not zipfile.is_zipfile(path):
            raise ArtifactError(
                f"{algo} selector file {path} is corrupt or not a policy file "
                f"(not a zip archive); {fix}"
            )
        if policy_file.has_description(path):
            self.policy, _ = policy_file.load_policy(path, algo)
        elif trusted:
            self.policy = _load_trusted(algo, path)
        else:
            raise ArtifactError(
                f"{path} has no {policy_file.DESCRIPTION}: loading it means letting SB3 "
                "unpickle it, which runs any code the file holds, so it is refused. If you "
                f"made it, load it as {algo}:path={path},trust=1 (or set {TRUST_ENV}=1), or "
                f"convert it once with `python -m ado_gym.policies.policy_file {path} "
                f"OUT.zip --algo {algo} --trust`"
            )
        self.observation_space = self.policy.observation_space
        self.algo = algo
        self.path = path
        self.name = algo if path == SHIPPED[algo] else f"{algo}:{os.path.basename(path)}"

    def reset(self, seed: int | None = None) -> None:
        pass

    def check_space(self, observation_space) -> None:
        """Raise ConfigError unless the env gives the observations the policy was trained
        on, in the same shapes. A joint-action env's budget keys (``BUDGET_KEYS``) may be
        extra: a model-only policy ignores them and runs at the env's reference budget."""
        from ado_gym.envs.observation import BUDGET_KEYS

        want, have = self.observation_space, observation_space
        extra = set(have.spaces) - set(want.spaces) - set(BUDGET_KEYS)
        if (
            extra
            or not set(want.spaces) <= set(have.spaces)
            or any(want[k].shape != have[k].shape for k in want.spaces)
        ):
            raise ConfigError(
                f"{self.path} was trained on observations "
                f"{ {k: s.shape for k, s in want.spaces.items()} }, this env "
                f"gives { {k: s.shape for k, s in have.spaces.items()} }"
            )

    def select(self, obs: dict, info: dict):
        """The model index, or (model, budget) for a policy trained on the joint action."""
        action, _ = self.policy.predict(
            {k: np.asarray(obs[k]) for k in self.observation_space.spaces}, deterministic=True
        )
        action = np.asarray(action).reshape(-1)
        return action.astype(np.int64) if action.size > 1 else int(action[0])

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass


def _load_trusted(algo: str, path: str):
    """The policy of a trusted SB3 zip through SB3's own (unpickling) ``load``."""
    from stable_baselines3 import DQN, PPO

    try:
        model = (PPO if algo == "ppo" else DQN).load(path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - SB3 raises anything on a bad file
        raise ArtifactError(
            f"{path} is not a readable {algo} model ({type(exc).__name__}: "
            f"{exc}); {policy_file.rebuild_hint(algo)}"
        ) from exc
    return model.policy
