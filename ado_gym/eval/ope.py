"""``ado-gym ope``: off-policy evaluation of selectors in the log-replay env.

For every selector, two returns:

- **online**: its episodes' returns in the recorded logs (``ado-gym compare``), on the
  trajectories it drove itself;
- **replay**: its return in the log-replay env (``envs.replay``), run over every episode
  of a dataset (``ado-gym dataset``): the trajectories of the recorded selectors, its own
  choices charged their logged counterfactual errors and latencies.

The replay return is an off-policy estimate with a known blind spot (the trajectory does
not follow the choices), so what matters is whether it ranks the selectors as the online
returns do: the table gives both ranks, Spearman's rank correlation and the pairs of
selectors the two orders disagree on. Writes ``ope.md`` and ``ope.json`` (atomically).
"""

from __future__ import annotations

import itertools
import json
import math
import os

import numpy as np

import ado_gym
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.metrics import mean_ci
from ado_gym.eval.runner import run_episode
from ado_gym.eval.sweep.files import log_paths
from ado_gym.io import atomic_write_text, holds_out_lock
from ado_gym.policies.base import file_spec, make_selector


def online_returns(logs) -> tuple[str, dict[str, list[float]]]:
    """(env id, {selector spec: episode returns}) of recorded logs.

    The specs are keys only here; ``ope`` builds them (``file_spec`` first).

    Raises:
        ArtifactError: no readable logs, logs of several envs, or a log whose meta lacks
            a selector string or a finite ``metrics.return``.
    """
    read = read_logs(log_paths(logs), required=True)
    if not read:
        raise ArtifactError(
            f"no readable logs in {' '.join(map(str, logs))}; record them with "
            "`ado-gym compare --env ENV --selectors ... --out DIR`"
        )
    envs = sorted({str(meta.get("env_id")) for _, meta in read})
    if len(envs) > 1:
        raise ArtifactError(f"the logs come from several envs ({', '.join(envs)}); pass one's")
    returns: dict[str, list[float]] = {}
    for _, meta in read:
        selector, ret = meta.get("selector"), meta["metrics"].get("return")
        if not isinstance(selector, str) or not selector:
            raise ArtifactError(
                f"a log in {' '.join(map(str, logs))} has no selector in its meta "
                f"(got {str(selector)[:40]!r}); record the logs again with `ado-gym compare`"
            )
        if isinstance(ret, bool) or not isinstance(ret, (int, float)) or not math.isfinite(ret):
            raise ArtifactError(
                f"a log of {selector[:60]!r} has metrics.return {str(ret)[:40]!r}, not a "
                "finite number; record the logs again with `ado-gym compare`"
            )
        returns.setdefault(selector, []).append(float(ret))
    return envs[0], returns


def replay_returns(env, spec) -> list[float]:
    """Returns of selector ``spec`` (a spec, or a selector built from one) in replay env
    ``env``, one per dataset episode (episode i replayed with seed i, so a stochastic
    selector is reproducible)."""
    selector = make_selector(spec) if isinstance(spec, str) else spec
    return [
        float(run_episode(env, selector, seed=i, options={"episode": i}).metrics["return"])
        for i in range(env.unwrapped.data.episodes)
    ]


def rank(values) -> np.ndarray:
    """Ranks, 1 = highest value (ties share the mean rank, as Spearman's rho needs)."""
    from scipy.stats import rankdata

    return rankdata(-np.asarray(values, dtype=np.float64))


@holds_out_lock("another ado-gym ope")
def ope(
    logs,
    dataset: str | None,
    out: str,
    selectors=None,
    env_id: str | None = None,
) -> dict:
    """Replay vs online return of every selector, their ranks and Spearman's rho.

    Args:
        logs: log files or folders of the online runs (``ado-gym compare``'s ``--out``).
        dataset: the replay env's dataset (id, folder or None: its default).
        out: folder for ``ope.md`` and ``ope.json``.
        selectors: selector specs to compare, as the user typed them (default: every
            registered selector in the logs; a plug-in or a ``trust`` flag found in a log
            is built only when named here).
        env_id: the replay env (default: ``ado_gym.REPLAY_ENV_IDS[0]``).

    Returns:
        The content of ``ope.json``: rows (selector, online and replay return with 95 %
        CIs and ranks), ``spearman`` (NaN with fewer than 3 selectors), ``disagreements``.

    Raises:
        ConfigError, ArtifactError: unknown selectors, a dataset of another env than
            the logs, unreadable logs or dataset.
    """
    import gymnasium as gym

    env_id = env_id or ado_gym.REPLAY_ENV_IDS[0]
    if env_id not in ado_gym.REPLAY_ENV_IDS:
        raise ConfigError(
            f"--env {env_id!r} is not a replay env: {', '.join(ado_gym.REPLAY_ENV_IDS)}"
        )
    online_env, online = online_returns(logs)
    named = tuple(selectors or ())
    selectors = list(dict.fromkeys(named or sorted(online)))
    missing = [s for s in selectors if s not in online]
    if missing:
        raise ConfigError(
            f"no online logs of {', '.join(missing)}; logged selectors: {', '.join(sorted(online))}"
        )
    # every selector built before the env and the first episode: a spec from a log is data
    # (``file_spec``), so only a spec the user typed can import a plug-in or trust a file
    built = {s: make_selector(file_spec(s, "a log's meta.selector", named)) for s in selectors}
    env = gym.make(env_id, **({} if dataset is None else {"dataset": dataset}))
    data = env.unwrapped.data
    recorded_on = data.block.get("env_id")
    if recorded_on != online_env:
        raise ConfigError(
            f"dataset {data.path} was recorded on {recorded_on}, the logs on {online_env}: "
            "make the dataset from logs of the same env (`ado-gym dataset LOGS ...`)"
        )
    rows = []
    for spec in selectors:
        on, on_ci = mean_ci(online[spec])
        off, off_ci = mean_ci(replay_returns(env, built[spec]))
        rows.append(
            {
                "selector": spec,
                "online_return": on,
                "online_ci": on_ci,
                "online_episodes": len(online[spec]),
                "replay_return": off,
                "replay_ci": off_ci,
                "replay_episodes": data.episodes,
            }
        )
    env.close()
    on_rank = rank([r["online_return"] for r in rows])
    off_rank = rank([r["replay_return"] for r in rows])
    for r, a, b in zip(rows, on_rank, off_rank, strict=True):
        r["online_rank"], r["replay_rank"] = float(a), float(b)
    rho = math.nan
    if len(rows) >= 3 and np.ptp(on_rank) > 0 and np.ptp(off_rank) > 0:
        from scipy.stats import spearmanr

        rho = float(spearmanr(on_rank, off_rank).statistic)
    disagreements = [
        [x["selector"], y["selector"]]
        for x, y in itertools.combinations(rows, 2)
        if np.sign(x["online_return"] - y["online_return"])
        != np.sign(x["replay_return"] - y["replay_return"])
    ]
    result = {
        "env_id": env_id,
        "online_env_id": online_env,
        "dataset": data.dataset_id or data.path,
        "dataset_episodes": data.episodes,
        "rows": rows,
        "spearman": rho,
        "disagreements": disagreements,
    }
    atomic_write_text(os.path.join(out, "ope.md"), format_ope(result) + "\n")
    atomic_write_text(
        os.path.join(out, "ope.json"), json.dumps(result, indent=2, default=float) + "\n"
    )
    return result


def _pm(mean: float, ci: float) -> str:
    return f"{mean:.2f}" if math.isnan(ci) else f"{mean:.2f} ± {ci:.2f}"


def format_ope(result: dict) -> str:
    """The OPE table as markdown, with Spearman's rho and the disagreeing pairs."""
    lines = [
        f"Off-policy evaluation: {result['env_id']} on {result['dataset']} "
        f"({result['dataset_episodes']} episodes) against online runs on "
        f"{result['online_env_id']} (return, mean ± 95 % CI)",
        "",
        "| selector | online return | online rank | replay return | replay rank |",
        "|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['selector']} | {_pm(r['online_return'], r['online_ci'])} "
            f"({r['online_episodes']} ep.) | {r['online_rank']:g} | "
            f"{_pm(r['replay_return'], r['replay_ci'])} | {r['replay_rank']:g} |"
        )
    rho = result["spearman"]
    lines += ["", f"Spearman rank correlation: {'n/a' if math.isnan(rho) else f'{rho:.2f}'}"]
    pairs = result["disagreements"]
    lines.append(
        "Pairs ordered differently: " + (", ".join(f"{a} / {b}" for a, b in pairs) or "none")
    )
    return "\n".join(lines)
