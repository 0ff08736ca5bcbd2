"""The hand-written bandit selectors against MABWiser's on the same recorded logs.

Run: ``python benchmarks/bench_bandits.py LOGS... [--seeds 5]`` (log files or folders of
``ado-gym compare``; needs ``pip install mabwiser``). Each log is a bandit problem with
full information: at decision t, arm i's reward is ``-(0.5 e_i + 0.05 C_i)``, the
error and compute terms of the env's reward with its default weights (e_i the logged
counterfactual error of model i, C_i its latency / control period); decisions before
every model is scored are skipped. For each pair (ours, MABWiser's):

- ``agree``: *the same history*: both learn from the rewards of the arms ours plays,
  and at each step the share of steps where the library would play the same arm;
  1.00 means the same selector, up to random draws (epsilon-greedy's exploration and
  Thompson's samples use different generators, so only their greedy choices count);
- ``reward ours / lib``: mean reward each reaches when it plays on its own;
- ``us/decision``: time per select + update, microseconds (median over logs);
- ``lines``: lines of code of our class and of the adapter the library needs.

Full-information Hedge has no counterpart in MABWiser (bandit feedback only) or in
Vowpal Wabbit / contextualbandits (contextual bandits, bandit feedback); the table
says so instead of pairing it with something else.
"""

from __future__ import annotations

import argparse
import inspect
import statistics
import time

import numpy as np
from timing import cli_main

from ado_gym.cli.options import positive_int
from ado_gym.eval.batch import read_logs
from ado_gym.eval.sweep.files import log_paths
from ado_gym.policies import bandits

WEIGHTS = (0.5, 0.05)  # RewardConfig's error and compute weights


def problem(arrays: dict) -> tuple[np.ndarray, np.ndarray]:
    """(T, n) rewards of every arm and (T, K + 1) contexts [terrain_now, 1] of a log."""
    errors = np.asarray(arrays["errors"], np.float64)
    used = (errors >= 0).all(axis=1)
    n = errors.shape[1]
    cost = np.asarray(arrays["competence"], np.float64)[:, 2 * n :]
    rewards = -(WEIGHTS[0] * errors + WEIGHTS[1] * cost)
    contexts = np.hstack([np.asarray(arrays["terrain_now"], np.float64), np.ones((len(errors), 1))])
    return rewards[used], contexts[used]


def fake_obs(n: int, context: np.ndarray) -> dict:
    """The observation keys the bandits read."""
    return {"active_model": np.zeros(n, np.float32), "terrain_now": context[:-1]}


class Ours:
    """One of ``ado_gym.policies.bandits``, stepped on a reward table."""

    def __init__(self, cls, seed: int, **kw) -> None:
        self.sel = cls(**kw)
        self.sel.reset(seed)

    def choose(self, n, context, greedy=False) -> int:
        sel = self.sel
        if greedy and isinstance(sel, bandits.EpsilonGreedySelector):
            sel._arms(fake_obs(n, context))
            untried = np.flatnonzero(sel.counts == 0)
            return int(untried[0]) if len(untried) else int(np.argmax(sel.means))
        return sel.select(fake_obs(n, context), {})

    def learn(self, n, context, arm: int, reward: float) -> None:
        self.sel.update(fake_obs(n, context), arm, reward, fake_obs(n, context), {})


class Lib:
    """The MABWiser adapter: what a selector built on the library would need."""

    def __init__(self, policy, seed: int, contextual: bool = False) -> None:
        from mabwiser.mab import MAB

        self.policy, self.seed, self.contextual = policy, seed, contextual
        self.mab: MAB | None = None
        self.MAB = MAB

    def choose(self, n, context, greedy=False) -> int:
        if self.mab is None:  # MABWiser predicts only after a first fit
            return 0
        if self.contextual:
            return int(self.mab.predict([context]))
        if greedy:
            expectations = self.mab.predict_expectations()
            return int(max(expectations, key=expectations.get))
        return int(self.mab.predict())

    def learn(self, n, context, arm: int, reward: float) -> None:
        ctx = {"contexts": [context]} if self.contextual else {}
        if self.mab is None:
            self.mab = self.MAB(list(range(n)), self.policy, seed=self.seed)
            self.mab.fit([arm], [reward], **ctx)
        else:
            self.mab.partial_fit([arm], [reward], **ctx)


def pairs(seed: int):
    """(name, ours, library, greedy-only agreement, library lines) per selector."""
    from mabwiser.mab import LearningPolicy

    adapter = len(inspect.getsource(Lib).splitlines())
    return [
        (
            "egreedy",
            Ours(bandits.EpsilonGreedySelector, seed, epsilon=0.1),
            Lib(LearningPolicy.EpsilonGreedy(epsilon=0.1), seed),
            True,
            adapter,
        ),
        (
            "ucb1",
            Ours(bandits.UCB1Selector, seed, c=1.0),
            Lib(LearningPolicy.UCB1(alpha=1.0), seed),
            False,
            adapter,
        ),
        (
            "thompson",
            Ours(bandits.ThompsonSelector, seed),
            # MABWiser's Thompson sampling is Beta-Bernoulli: a reward counts as 1 above -0.1
            Lib(LearningPolicy.ThompsonSampling(binarizer=lambda arm, r: r > -0.1), seed),
            False,
            adapter,
        ),
        (
            "linucb",
            Ours(bandits.LinUCBSelector, seed, alpha=1.0, reg=1.0),
            Lib(LearningPolicy.LinUCB(alpha=1.0, l2_lambda=1.0), seed, contextual=True),
            False,
            adapter,
        ),
    ]


def play(agent, rewards, contexts) -> tuple[float, float]:
    """(mean reward, seconds per decision) of ``agent`` playing the table on its own."""
    n = rewards.shape[1]
    total, start = 0.0, time.perf_counter()
    for r, x in zip(rewards, contexts, strict=True):
        arm = agent.choose(n, x)
        agent.learn(n, x, arm, float(r[arm]))
        total += r[arm]
    return total / len(rewards), (time.perf_counter() - start) / len(rewards)


def agreement(ours, lib, rewards, contexts, greedy: bool) -> float:
    """Share of steps where ``lib`` would play ours' arm, both learning ours' history."""
    n, same = rewards.shape[1], 0
    for r, x in zip(rewards, contexts, strict=True):
        mine = ours.choose(n, x)
        same += lib.choose(n, x, greedy) == (ours.choose(n, x, True) if greedy else mine)
        ours.learn(n, x, mine, float(r[mine]))
        lib.learn(n, x, mine, float(r[mine]))
    return same / len(rewards)


def lines_of(cls) -> int:
    return len(inspect.getsource(cls).splitlines())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("logs", nargs="+", help="log files or folders of ado-gym compare")
    parser.add_argument("--seeds", type=positive_int, default=5, help="selector seeds per log")
    args = parser.parse_args()
    tables = [problem(a) for a, _ in read_logs(log_paths(args.logs))]
    tables = [t for t in tables if len(t[0])]
    if not tables:
        parser.error(
            "no decision of these logs has every model scored: pass logs or folders "
            "of ado-gym compare"
        )
    steps = sum(len(r) for r, _ in tables)
    print(f"{len(tables)} logs, {steps} decisions with every model scored, {args.seeds} seeds\n")
    print(
        "| selector | agree (same history) | reward ours | reward MABWiser | "
        "us/decision ours | us/decision MABWiser | lines ours | lines adapter |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    classes = {
        "egreedy": bandits.EpsilonGreedySelector,
        "ucb1": bandits.UCB1Selector,
        "thompson": bandits.ThompsonSelector,
        "linucb": bandits.LinUCBSelector,
    }
    for i, name in enumerate(classes):
        agree, r_ours, r_lib, t_ours, t_lib = [], [], [], [], []
        for seed in range(args.seeds):
            for rewards, contexts in tables:
                _, ours, lib, greedy, adapter = pairs(seed)[i]
                agree.append(agreement(ours, lib, rewards, contexts, greedy))
                _, ours, lib, _, _ = pairs(seed)[i]
                mean, sec = play(ours, rewards, contexts)
                r_ours.append(mean)
                t_ours.append(sec)
                mean, sec = play(lib, rewards, contexts)
                r_lib.append(mean)
                t_lib.append(sec)
        print(
            f"| {name} | {np.mean(agree):.2f} | {np.mean(r_ours):.4f} | {np.mean(r_lib):.4f} | "
            f"{1e6 * statistics.median(t_ours):.0f} | {1e6 * statistics.median(t_lib):.0f} | "
            f"{lines_of(classes[name])} | {adapter} |"
        )
    print(
        f"| hedge | no counterpart (full information) | | | | | "
        f"{lines_of(bandits.HedgeSelector)} | |"
    )


if __name__ == "__main__":
    cli_main(main)
