"""A competence prior fitted to recorded episodes: each model's error statistics per cluster.

ADO's competence map tracks, per model i and terrain cluster k, an exponential moving
average of the counterfactual error e_i weighted by the responsibility P(k | xi) of the
window (``orchestration.competence``). A prior gives that map a starting point. Fitted to
logs, it holds the quantities the EMAs estimate, over every window the logs scored:

- ``E_ik = sum_c p_ck e_ic / sum_c p_ck``, ``V_ik = sum_c p_ck (e_ic - E_ik)^2 / sum_c p_ck``
  and ``W_ik = sum_c p_ck``, where c runs over the control cycles with a scored window and
  p_c is P(k | xi) at that window's start (``cycle_p_start``);
- ``E_i``, ``V_i``: the same unweighted, ``count_i`` the number of scored windows;
- ``C_i``: the model's nominal latency as a fraction of the 20 ms control period.

Unlike a map saved at the end of one episode (``save_competence``), which an EMA of rate
0.05 leaves dominated by the last few seconds (for a run that strands, the stall), this
weighs every window of every episode alike, so several training runs of different models
add up to one estimate. The logs must come from the env the prior is for (same models,
same K) and, by the benchmark's protocol, from training-split courses: ``fit_prior``
refuses validation and test courses and the named courses results are reported on
unless told otherwise.
"""

from __future__ import annotations

import json

import numpy as np

from ado_gym.config import SimConfig
from ado_gym.errors import ConfigError
from ado_gym.eval.batch import read_logs
from ado_gym.eval.sweep.files import log_paths
from ado_gym.orchestration.competence import CompetenceMap


def is_training_log(meta: dict) -> bool:
    """True for an episode on a procedural hazard course of the training split."""
    kwargs = meta.get("env_kwargs", {})
    return meta.get("course") == "hazards" and kwargs.get("course_split", "train") == "train"


def fit_prior(items, held_out: bool = False, eta: float = 0.05) -> tuple[CompetenceMap, dict]:
    """The competence map of the episode logs under ``items`` (files or folders).

    Args:
        items: log files or folders of them (compare's ``--out``).
        held_out: also accept logs of validation or test courses or of named courses
            (a prior fitted on them tunes on the courses results are reported on).
        eta: learning rate stored in the map's header (the env replaces it by its own).

    Returns:
        (map, summary): summary has the episodes used per selector, the windows per
        model and each log's env id, for the prior's metadata.

    Raises:
        ConfigError: no readable log, logs of different model libraries or K, logs
            without per-cycle errors (format 1), or held-out logs without ``held_out``.
    """
    read = read_logs(log_paths(items), required=True)
    if not read:
        raise ConfigError(
            f"no readable logs in {' '.join(map(str, items))}; record some with "
            "`ado-gym compare --env ADOOffroadProcedural-v0 --env-kwargs "
            '\'{"course_split": "train"}\'`'
        )
    if any("cycle_errors" not in a or "cycle_p_start" not in a for a, _ in read):
        raise ConfigError(
            "some logs have no per-cycle errors (log format 1); record them again with "
            "`ado-gym compare`"
        )
    names = {tuple(a["model_names"].tolist()) for a, _ in read}
    ks = {a["cycle_p_start"].shape[1] for a, _ in read}
    if len(names) != 1 or len(ks) != 1:
        raise ConfigError(
            f"the logs come from different model libraries or cluster counts "
            f"({[list(x) for x in sorted(names)]}, K {sorted(ks)}); fit a prior on the logs "
            "of one env"
        )
    if not held_out:
        bad = sorted({_where(m) for _, m in read if not is_training_log(m)})
        if bad:
            raise ConfigError(
                f"logs of held-out courses ({', '.join(bad)}): fit priors on training-split "
                "courses (course_split train) or pass --held-out to allow them"
            )
    (model_names,) = names
    (k,) = ks
    n = len(model_names)
    # weighted sums per model and column: the K clusters, then the global entry as a
    # column of responsibility 1 on every scored window
    w, we, wee = (np.zeros((n, k + 1)) for _ in range(3))
    latency_ms = np.zeros(n)
    episodes: dict[str, int] = {}
    for arrays, meta in read:
        e, p = arrays["cycle_errors"], arrays["cycle_p_start"]  # (C, n), (C, K)
        scored = (e >= 0) & (p.sum(1, keepdims=True) > 0)  # (C, n)
        p = np.hstack([p, np.ones((len(p), 1))])  # (C, K + 1)
        e = np.where(scored, e, 0.0)
        for i in range(n):
            pi = p * scored[:, i : i + 1]  # unscored windows weigh nothing
            w[i] += pi.sum(0)
            we[i] += pi.T @ e[:, i]
            wee[i] += pi.T @ e[:, i] ** 2
        latency_ms = np.maximum(latency_ms, arrays["model_latency_ms"])
        name = str(meta.get("selector", "?"))
        episodes[name] = episodes.get(name, 0) + 1
    safe = np.where(w > 0, w, 1.0)
    mean = np.where(w > 0, we / safe, 0.0)
    var = np.where(w > 0, np.maximum(wee / safe - mean**2, 0.0), 0.0)
    out = CompetenceMap(model_names, k, eta)
    out.E_k, out.V_k, out.W_k = mean[:, :k], var[:, :k], w[:, :k]
    out.E, out.V, out.count = mean[:, k], var[:, k], w[:, k].round().astype(np.int64)
    # C as the env keeps it: the latency as a fraction of the control period (at every
    # reset the env folds each model's nominal latency into it at its eta)
    out.C = latency_ms / (1000 * SimConfig().control_period)
    summary = {
        "episodes": dict(sorted(episodes.items())),
        "windows": {m: int(c) for m, c in zip(model_names, out.count, strict=True)},
        "env_ids": sorted({str(m.get("env_id", "?")) for _, m in read}),
    }
    return out, summary


def _where(meta: dict) -> str:
    split = meta.get("env_kwargs", {}).get("course_split", "train")
    course = meta.get("course", "?")
    return f"{course} ({split} split)" if course == "hazards" else str(course)


def cluster_names(k: int) -> list[str]:
    """Names of the K clusters: the shipped camera classifier's majority class per cluster
    (``cluster_class`` in its header) when it has K clusters, else ``cluster j``."""
    from ado_gym.perception.classifier import TerrainGMM

    names = TerrainGMM.load().header.get("cluster_class")
    if isinstance(names, list) and len(names) == k and all(isinstance(n, str) for n in names):
        return [f"{j} {n}" for j, n in enumerate(names)]
    return [f"cluster {j}" for j in range(k)]


def format_prior(m: CompetenceMap, names=None) -> str:
    """A markdown table of E_ik (V_ik) per model and cluster (``names``, default
    ``cluster j``), and each model's weights."""
    names = names or [f"cluster {j}" for j in range(m.k)]
    lines = [
        "| model | " + " | ".join(names) + " | all |",
        "|---|" + "---:|" * (m.k + 1),
    ]
    for i, model in enumerate(m.model_names):
        cells = [
            f"{m.E_k[i, j]:.3f} ({m.V_k[i, j]:.3f})" if m.W_k[i, j] > 0 else "-" for j in range(m.k)
        ]
        lines.append(f"| {model} | " + " | ".join(cells) + f" | {m.E[i]:.3f} ({m.V[i]:.3f}) |")
    lines.append("")
    lines.append("E (V) of each model's counterfactual error; weights (windows x responsibility):")
    lines.append(
        json.dumps({model: m.W_k[i].round(1).tolist() for i, model in enumerate(m.model_names)})
    )
    return "\n".join(lines)
