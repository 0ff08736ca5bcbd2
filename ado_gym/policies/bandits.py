"""Bandit and simple selectors: baselines that learn which model to use within an episode.

Every selector here is numpy only and seeded: ``reset(seed)`` makes
``np.random.default_rng(seed)`` and forgets what was learned, so one seed gives one
action sequence and each episode starts from scratch (a bandit learns *within* an
episode). The number of models n is taken from ``obs["active_model"]`` on the first
``select`` (or ``update``) unless given to the constructor.

- ``RandomSelector``: uniform over the models.
- ``EpsilonGreedySelector``, ``UCB1Selector``, ``ThompsonSelector``: classic bandits on
  the env reward of the chosen model (bandit feedback: one arm per step).
- ``LinUCBSelector``: disjoint LinUCB with the terrain responsibilities as context;
  ``LinUCBAheadSelector`` adds the terrain ahead to it.
- ``HedgeSelector``: full information, learns from every model's counterfactual error.
- ``WindowOracleSelector``: the closed-loop "hindsight of the last window" oracle.
"""

from __future__ import annotations

import math

import numpy as np

from ado_gym.config import check_number
from ado_gym.envs.observation import UNSCORED, unpack_competence
from ado_gym.errors import ConfigError


def argmax_random_ties(values: np.ndarray, rng: np.random.Generator) -> int:
    """Index of the maximum, ties broken uniformly with ``rng``.

    Plain ``np.argmax`` would always favour model 0 while estimates are still equal.
    """
    best = np.flatnonzero(values >= np.max(values) - 1e-12)
    return int(best[0] if len(best) == 1 else rng.choice(best))


class _ArmSelector:
    """Shared plumbing: the rng, the lazily known number of arms, the learned state.

    Subclasses set ``name`` and implement ``_allocate`` (fresh statistics for
    ``self.n`` arms), ``select`` and ``update``.
    """

    name = "arms"

    def __init__(self, n: int | None = None) -> None:
        if n is not None:
            n = int(check_number(f"{self.name} parameter n", n, 1, integer=True))
        self._n_given = n
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.n = self._n_given
        if self.n is not None:
            self._allocate()

    def _arms(self, obs: dict) -> int:
        """Number of arms, allocating the statistics the first time it is known."""
        n = int(np.asarray(obs["active_model"]).shape[-1])
        if self.n is None:
            self.n = n
            self._allocate()
        elif n != self.n:
            raise ValueError(f"{self.name}: observation has {n} models, selector has {self.n}")
        return self.n

    def _allocate(self) -> None:
        pass


class RandomSelector(_ArmSelector):
    """Uniformly random model each step (the floor any learner must beat)."""

    name = "random"

    def select(self, obs: dict, info: dict) -> int:
        return int(self.rng.integers(self._arms(obs)))

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass


class _MeanRewardBandit(_ArmSelector):
    """Sample-mean estimates of each arm's env reward (counts and sums)."""

    def _allocate(self) -> None:
        self.counts = np.zeros(self.n, dtype=np.int64)
        self.sums = np.zeros(self.n)

    @property
    def means(self) -> np.ndarray:
        """(n,) sample mean reward per arm; 0 for untried arms."""
        return self.sums / np.maximum(self.counts, 1)

    def update(self, obs, action, reward, next_obs, info) -> None:
        self._arms(obs)
        self.counts[action] += 1
        self.sums[action] += float(reward)


class EpsilonGreedySelector(_MeanRewardBandit):
    """Epsilon-greedy on sample-mean rewards; untried arms are pulled first.

    Args:
        epsilon: probability of a uniformly random arm, in [0, 1].
        n: number of models (default: from the first observation).
    """

    name = "egreedy"

    def __init__(self, epsilon: float = 0.1, n: int | None = None) -> None:
        self.epsilon = check_number(f"{self.name} parameter epsilon", epsilon, 0.0, 1.0)
        super().__init__(n)

    def select(self, obs: dict, info: dict) -> int:
        n = self._arms(obs)
        untried = np.flatnonzero(self.counts == 0)
        if len(untried):
            return int(self.rng.choice(untried))
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(n))
        return argmax_random_ties(self.means, self.rng)


class UCB1Selector(_MeanRewardBandit):
    """UCB1 (Auer et al. 2002): mean + c * sqrt(2 ln t / n_a), each arm once first.

    UCB1's bonus assumes rewards in [0, 1]; the env's rewards are not (progress in metres
    minus weighted time, error and compute terms), so ``c`` scales the bonus to the
    reward's spread: c = 1 is textbook UCB1, larger explores more.

    Args:
        c: exploration scale, >= 0 (0 is greedy after the first round).
        n: number of models (default: from the first observation).
    """

    name = "ucb1"

    def __init__(self, c: float = 1.0, n: int | None = None) -> None:
        self.c = check_number(f"{self.name} parameter c", c, 0.0)
        super().__init__(n)

    def select(self, obs: dict, info: dict) -> int:
        self._arms(obs)
        untried = np.flatnonzero(self.counts == 0)
        if len(untried):
            return int(untried[0])
        t = self.counts.sum()
        bonus = self.c * np.sqrt(2.0 * math.log(t) / self.counts)
        return argmax_random_ties(self.means + bonus, self.rng)


class ThompsonSelector(_ArmSelector):
    """Gaussian Thompson sampling: N(0, prior_var) prior, known noise variance.

    The conjugate posterior of arm a after n_a rewards with sum s_a has precision
    1 / prior_var + n_a / noise_var and mean (s_a / noise_var) / precision; each step
    draws one sample per arm and plays the largest.

    Args:
        prior_var: prior variance of an arm's mean reward, > 0.
        noise_var: assumed variance of a single reward around its mean, > 0.
        n: number of models (default: from the first observation).
    """

    name = "thompson"

    def __init__(
        self, prior_var: float = 1.0, noise_var: float = 1.0, n: int | None = None
    ) -> None:
        self.prior_var = check_number(
            f"{self.name} parameter prior_var", prior_var, 0.0, low_open=True
        )
        self.noise_var = check_number(
            f"{self.name} parameter noise_var", noise_var, 0.0, low_open=True
        )
        super().__init__(n)

    def _allocate(self) -> None:
        self.counts = np.zeros(self.n, dtype=np.int64)
        self.sums = np.zeros(self.n)

    def _posterior(self) -> tuple[np.ndarray, np.ndarray]:
        precision = 1.0 / self.prior_var + self.counts / self.noise_var
        return (self.sums / self.noise_var) / precision, 1.0 / precision

    @property
    def means(self) -> np.ndarray:
        """(n,) posterior mean reward per arm."""
        return self._posterior()[0]

    def select(self, obs: dict, info: dict) -> int:
        self._arms(obs)
        mean, var = self._posterior()
        return argmax_random_ties(self.rng.normal(mean, np.sqrt(var)), self.rng)

    def update(self, obs, action, reward, next_obs, info) -> None:
        self._arms(obs)
        self.counts[action] += 1
        self.sums[action] += float(reward)


class LinUCBSelector(_ArmSelector):
    """Disjoint LinUCB (Li et al. 2010) with context x = [terrain_now, 1].

    ``terrain_now`` is P(k | xi) at the robot, so each arm learns a linear reward model
    over the terrain clusters plus a bias, and the bonus alpha * sqrt(x^T A_a^-1 x)
    explores where an arm has seen little of the current terrain. A_a^-1 is kept by
    Sherman-Morrison updates (no inversion per step).

    Args:
        alpha: exploration scale, >= 0.
        reg: ridge regulariser (A_a starts as reg * I), > 0.
        n: number of models (default: from the first observation).
    """

    name = "linucb"

    def __init__(self, alpha: float = 1.0, reg: float = 1.0, n: int | None = None) -> None:
        self.alpha = check_number(f"{self.name} parameter alpha", alpha, 0.0)
        self.reg = check_number(f"{self.name} parameter reg", reg, 0.0, low_open=True)
        super().__init__(n)

    def reset(self, seed: int | None = None) -> None:
        # the context size is only known from an observation, so allocate lazily
        self.A_inv = self.b = None
        super().reset(seed)

    @staticmethod
    def context(obs: dict) -> np.ndarray:
        """x = [P(k | xi) at the robot..., 1]."""
        return np.append(np.asarray(obs["terrain_now"], dtype=np.float64).ravel(), 1.0)

    def _prepare(self, obs: dict) -> np.ndarray:
        n = self._arms(obs)
        x = self.context(obs)
        if self.A_inv is None:
            self.A_inv = np.repeat(np.eye(len(x))[None] / self.reg, n, axis=0)
            self.b = np.zeros((n, len(x)))
        return x

    def ucb(self, obs: dict) -> np.ndarray:
        """(n,) upper confidence bound of each arm's reward in this context."""
        x = self._prepare(obs)
        theta = np.einsum("aij,aj->ai", self.A_inv, self.b)
        width = np.sqrt(np.maximum(np.einsum("i,aij,j->a", x, self.A_inv, x), 0.0))
        return theta @ x + self.alpha * width

    def select(self, obs: dict, info: dict) -> int:
        return argmax_random_ties(self.ucb(obs), self.rng)

    def update(self, obs, action, reward, next_obs, info) -> None:
        x = self._prepare(obs)  # the context the action was chosen in
        A_inv = self.A_inv[action]
        Ax = A_inv @ x
        self.A_inv[action] = A_inv - np.outer(Ax, Ax) / (1.0 + x @ Ax)
        self.b[action] += float(reward) * x


class LinUCBAheadSelector(LinUCBSelector):
    """LinUCB on the terrain ahead: context x = [terrain_ahead, terrain_now, 1].

    ``terrain_ahead`` is P(k | xi) along the plan, so each arm's linear reward model can
    tell the terrain the robot is about to meet from the one under it and switch before
    the hazard rather than on it. Same parameters as ``LinUCBSelector``.
    """

    name = "linucb-ahead"

    @staticmethod
    def context(obs: dict) -> np.ndarray:
        """x = [P(k | xi) ahead..., P(k | xi) at the robot..., 1]."""
        if "terrain_ahead" not in obs:
            raise ConfigError("linucb-ahead: the observation has no 'terrain_ahead'")
        ahead = np.asarray(obs["terrain_ahead"], dtype=np.float64).ravel()
        return np.concatenate([ahead, LinUCBSelector.context(obs)])


class HedgeSelector(_ArmSelector):
    """Full-information exponential weights on every model's counterfactual loss.

    After each step every model i with a score gets loss
    ``error_weight * info["errors"][i] + compute_weight * C_i`` (C from ``next_obs``'s
    competence, the latency as a fraction of the control period, 0 until the model has
    run) and log-weight ``-= eta * loss``. Models still ``UNSCORED`` get the mean loss
    of the scored ones that step: Hedge is invariant to a shift common to all losses,
    so this leaves them neutral, whereas leaving their weight untouched would amount to
    a zero loss and favour the models it knows least about. The default weights match
    ``RewardConfig``'s error and compute weights.

    By default the model is *sampled* from the normalised weights with the selector's
    rng (the randomised algorithm, whose regret bound needs it); ``greedy=1`` plays the
    heaviest model instead, which switches less.

    Args:
        eta: learning rate, > 0.
        error_weight, compute_weight: loss weights, >= 0.
        greedy: 0 to sample from the weights, 1 for the argmax.
        n: number of models (default: from the first observation).
    """

    name = "hedge"

    def __init__(
        self,
        eta: float = 0.5,
        error_weight: float = 0.5,
        compute_weight: float = 0.05,
        greedy: int = 0,
        n: int | None = None,
    ) -> None:
        self.eta = check_number(f"{self.name} parameter eta", eta, 0.0, low_open=True)
        self.error_weight = check_number(f"{self.name} parameter error_weight", error_weight, 0.0)
        self.compute_weight = check_number(
            f"{self.name} parameter compute_weight", compute_weight, 0.0
        )
        self.greedy = bool(
            check_number(f"{self.name} parameter greedy", greedy, 0, 1, integer=True)
        )
        super().__init__(n)

    def _allocate(self) -> None:
        self.log_w = np.zeros(self.n)
        self.cum_loss = np.zeros(self.n)

    @property
    def weights(self) -> np.ndarray:
        """(n,) normalised weights (a probability vector)."""
        w = np.exp(self.log_w - self.log_w.max())
        return w / w.sum()

    def losses(self, next_obs: dict, info: dict) -> np.ndarray | None:
        """(n,) this step's loss per model (unscored ones neutral), or None if none scored."""
        errors = np.asarray(info["errors"], dtype=np.float64)
        scored = errors != UNSCORED
        if not scored.any():
            return None
        cost = unpack_competence(next_obs)[2]
        loss = self.error_weight * errors + self.compute_weight * cost
        loss[~scored] = loss[scored].mean()
        return loss

    def select(self, obs: dict, info: dict) -> int:
        self._arms(obs)
        if self.greedy:
            return argmax_random_ties(self.log_w, self.rng)
        return int(self.rng.choice(self.n, p=self.weights))

    def update(self, obs, action, reward, next_obs, info) -> None:
        self._arms(obs)
        loss = self.losses(next_obs, info)
        if loss is None:
            return
        self.cum_loss += loss
        self.log_w -= self.eta * loss
        self.log_w -= self.log_w.max()  # keep the exponent bounded over long episodes


class WindowOracleSelector(_ArmSelector):
    """Closed-loop oracle: the model with the lowest latest counterfactual error.

    Score of model i: ``info["errors"][i] + compute_weight * C_i``; the lowest scored
    model is played. This is "hindsight of the last window": each error is measured on
    the replay window that has just passed, so the choice is one window behind the
    terrain actually ahead. The true hindsight oracle (the per-step minimum error over
    recorded logs) lives in the offline sweep, not here.

    Unscored models (error -1) are left out rather than explored: counterfactual replay
    scores the inactive models on its own schedule whatever is played, so they become
    known without being driven. Until any model is scored (the first window of an
    episode) it keeps the active model (model 0 after reset).

    Args:
        compute_weight: weight of C (latency / control period), >= 0.
        n: number of models (default: from the first observation).
    """

    name = "oracle"

    def __init__(self, compute_weight: float = 0.0, n: int | None = None) -> None:
        self.compute_weight = check_number(
            f"{self.name} parameter compute_weight", compute_weight, 0.0
        )
        super().__init__(n)

    def select(self, obs: dict, info: dict) -> int:
        self._arms(obs)
        errors = np.asarray(info.get("errors", np.full(self.n, UNSCORED)), dtype=np.float64)
        scored = errors != UNSCORED
        if not scored.any():
            return int(np.argmax(obs["active_model"]))
        score = errors + self.compute_weight * unpack_competence(obs)[2]
        score[~scored] = np.inf
        return int(np.argmin(score))  # ties go to the lower index (the library is cheapest first)

    def update(self, obs, action, reward, next_obs, info) -> None:
        pass
