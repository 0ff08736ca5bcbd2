"""Bad inputs a user can give ado-gym, each run and classified: the table of docs/reliability.md.

    python benchmarks/bad_inputs.py            # run every case, print the table
    python benchmarks/bad_inputs.py --write    # and put the table into docs/reliability.md
    python benchmarks/bad_inputs.py --list     # every case with its outcome

A case is one call with one bad input (a config value, a corrupt or crafted file, a
signal to a running batch). It passes when it ends in a one-line ``AdoGymError`` (a
"clear error"), or, where a case is marked ``may_pass``, in a result shown to be safe (a
bit flip in a byte the loader never uses leaves an identical load; a stale lock is taken
over). Anything else, another exception type, a multi-line message or a bad input
accepted, counts as a traceback. Cases that plant code in a file count a run if the
code's marker file appears. ``tests/reliability/test_bad_inputs.py`` runs every case as a
test; the corruption suite truncates and bit-flips every shipped artefact.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import dataclasses
import functools
import io
import json
import math
import os
import pickle
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), os.pardir))
DOC = os.path.join(ROOT, "docs", "reliability.md")
BEGIN, END = "<!-- bad-inputs:begin -->", "<!-- bad-inputs:end -->"
#: Truncation points and single-bit flips per artefact of the corruption suite.
TRUNCATIONS = 8
FLIPS = 40


@dataclasses.dataclass
class Case:
    """One bad input.

    Attributes:
        group: the input class (a row of the table). name: what is tried.
        run: ``run(scratch_dir)``; must raise an ``AdoGymError`` unless ``may_pass``.
        may_pass: returning is fine when ``run`` returns True (it checked the result is
            safe, e.g. an identical load); returning False counts as accepted bad input.
        marker: a file whose appearance means code from the input ran.
        pending: where the fix of a case still failing belongs (its test is an expected
            failure until then; the table counts it as a traceback).
    """

    group: str
    name: str
    run: Callable[[str], object]
    may_pass: bool = False
    marker: str | None = None
    pending: str = ""


@dataclasses.dataclass
class Outcome:
    case: Case
    kind: str  # "clear", "safe", "traceback"
    detail: str
    code_ran: bool = False


def run_case(case: Case, scratch: str) -> Outcome:
    """Run one case in its own folder under ``scratch`` and classify what happened."""
    from ado_gym.errors import AdoGymError

    folder = tempfile.mkdtemp(dir=scratch)
    kind, detail = "traceback", ""
    try:
        result = case.run(folder)
    except AdoGymError as exc:
        text = str(exc)
        kind = "clear" if text and "\n" not in text else "traceback"
        detail = text if kind == "clear" else f"multi-line message: {text!r}"
    except BaseException as exc:  # noqa: BLE001 - what we classify
        if isinstance(exc, KeyboardInterrupt):
            raise
        detail = f"{type(exc).__name__}: {exc}"
    else:
        if case.may_pass and result is True:
            kind, detail = "safe", "handled without error (result checked)"
        else:
            detail = f"accepted: returned {result!r}"
    code_ran = bool(case.marker and os.path.exists(case.marker))
    shutil.rmtree(folder, ignore_errors=True)
    return Outcome(case, kind, detail.splitlines()[0][:300] if detail else "", code_ran)


# -- helpers -----------------------------------------------------------------------------------


def _write(folder: str, name: str, data: bytes | str) -> str:
    path = os.path.join(folder, name)
    with open(path, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
    return path


def _npz(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _env_config(**kw):
    from ado_gym.envs.config import EnvConfig

    return EnvConfig.from_kwargs(**kw)


class _Evil:
    """Unpickling this creates ``path``: what a malicious file would do, made harmless."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def evil_sb3_zip(path: str, marker: str) -> str:
    """An SB3-style zip whose ``data`` entry carries a cloudpickle payload (as SB3 stores
    spaces and classes): SB3's ``load`` runs it while reading the file."""
    payload = base64.b64encode(pickle.dumps(_Evil(marker))).decode()
    data = {
        "policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": payload},
        "observation_space": {
            ":type:": "<class 'gymnasium.spaces.dict.Dict'>",
            ":serialized:": payload,
        },
    }
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps(data))
        zf.writestr("policy.pth", b"")
        zf.writestr("_stable_baselines3_version", "2.3.0")
    return path


def evil_described_zip(path: str, marker: str) -> str:
    """A zip with a valid description whose ``policy.pth`` is a pickle payload."""
    from ado_gym.policies import policy_file
    from ado_gym.policies.sb3 import SHIPPED

    with zipfile.ZipFile(SHIPPED["ppo"]) as zf:
        desc = zf.read(policy_file.DESCRIPTION)
    import torch

    buf = io.BytesIO()
    torch.save({"x": torch.zeros(1)}, buf)  # a real torch zip, its data.pkl replaced below
    src = zipfile.ZipFile(buf)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            body = src.read(info)
            if info.filename.endswith("data.pkl"):
                body = pickle.dumps(_Evil(marker), protocol=2)
            dst.writestr(info, body)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr(policy_file.DESCRIPTION, desc)
        zf.writestr(policy_file.WEIGHTS, out.getvalue())
    return path


def small_log(
    path: str, steps: int = 12, nan: bool = False, meta: dict | None = None, v2: bool = True
) -> str:
    """A log with every array ``read_log`` checks (the shapes an episode writes); ``meta``
    replaces keys of its meta (``{"selector": ...}``; a value ``...`` removes the key);
    ``v2``: with the per-cycle arrays of log format 2 (what ``dataset`` and ``fit-prior``
    need)."""
    from ado_gym.eval.logs import OBS_KEYS, write_log

    n, k, c = 3, 5, steps * 10  # the fast variant decides every 10 control cycles
    rng = np.random.default_rng(0)
    arrays = {
        "competence": rng.random((steps, 3 * n)).astype(np.float32),
        "competence_map": rng.random((steps, 2 * n * k)).astype(np.float32),
        "terrain_now": np.full((steps, k), 0.2, np.float32),
        "terrain_ahead": np.full((steps, k), 0.2, np.float32),
        "vehicle": rng.random((steps, 8)).astype(np.float32),
        "action": rng.integers(0, n, steps),
        "errors": rng.random((steps, n)),
        "reward": rng.random(steps),
        "latency_ms": np.full(steps, 2.7),
        "overhead_ms": np.full(steps, 1.0),
        "terrain_class": np.zeros(steps, np.int64),
        "progress_m": np.linspace(0, 3, steps),
        "time_s": np.linspace(0, 1, steps),
        "states": rng.random((c, 12)).astype(np.float32),
        "controls": rng.random((c, 2)).astype(np.float32),
        "cycle_model": np.zeros(c, np.int64),
        "model_latency_ms": np.array([2.7, 12.5, 17.4]),
        "model_names": np.array(["M1", "M2", "M3"]),
        "replay_ms": np.array([0.6, 1.9, 2.3]),
        "inactive_every": np.asarray(5),
    }
    if v2:
        arrays.update(
            {
                "format_version": np.asarray(2),
                "cycle_errors": rng.random((c, n)),
                "cycle_replayed": np.ones((c, n), bool),
                "cycle_p_start": np.full((c, k), 0.2),
                "cycle_overhead_ms": np.full(c, 0.2),
                "start_terrain_class": np.asarray(0),
                "start_progress_m": np.asarray(0.0),
                "start_time_s": np.asarray(0.0),
                **{f"final_{key}": arrays[key][-1] for key in OBS_KEYS},
            }
        )
    if nan:
        arrays["reward"][3] = np.nan
    doc = {
        "env_id": "ADOOffroadFast-v0",
        "env_kwargs": {},
        "options": {},
        "selector": "fixed-m1",
        "seed": 0,
        "course": "testbed",
        "metrics": {"success": True, "return": 1.0, "outcome": "success"},
    }
    for key, value in (meta or {}).items():
        if value is ...:
            doc.pop(key, None)
        else:
            doc[key] = value
    write_log(path, arrays, doc)
    return path


def small_dataset(path: str, samples: int = 200) -> str:
    """A dataset in ``collect``'s layout: one training and one held-out course."""
    rng = np.random.default_rng(0)
    half = samples // 2
    data = {
        "t": np.concatenate([np.arange(half), np.arange(samples - half)]).astype(np.float32) * 0.02,
        "states": rng.random((samples, 12)).astype(np.float32),
        "controls": rng.uniform(-1, 1, (samples, 2)).astype(np.float32),
        "classes": np.zeros(samples, np.uint8),
        "wheel_classes": np.zeros((samples, 4), np.uint8),
        "episode": np.repeat([0, 1], [half, samples - half]).astype(np.int32),
        "episode_course": np.array([0, 1], np.int32),
        "episode_seed": np.array([1, 2]),
        "course_names": np.array(["flat", "testbed"]),
        "course_split": np.array(["train", "heldout"]),
        "course_heights": np.zeros((2, 17, 17), np.float32),
        "course_labels": np.zeros((2, 17, 17), np.uint8),
        "course_origin": np.full((2, 2), -4.0, np.float32),
        "course_resolution": np.full(2, 0.5, np.float32),
        "summary": np.asarray(json.dumps({"samples": samples})),
    }
    with open(path, "wb") as fh:
        fh.write(_npz(data))
    return path


def competence_map_file(path: str) -> str:
    from ado_gym.orchestration.competence import CompetenceMap

    cm = CompetenceMap(("M1", "M2", "M3"), 5)
    rng = np.random.default_rng(0)
    for i in range(30):
        cm.update_error(i % 3, float(rng.random()), rng.dirichlet(np.ones(5)))
        cm.update_cost(i % 3, 0.1 * (1 + i % 3))
    cm.save(path)
    return path


# -- the corruption suite ----------------------------------------------------------------------


def _artefacts(fixtures: str) -> dict[str, tuple[str, Callable[[str], object]]]:
    """{name: (file, load(path) -> comparable content)} of every artefact the suite damages."""
    from ado_gym.dynamics.m2_residual import M2_WEIGHTS, BicycleResidual
    from ado_gym.dynamics.m3_terrain_net import M3_WEIGHTS, TerrainNet
    from ado_gym.eval.logs import read_log
    from ado_gym.orchestration.competence import CompetenceMap
    from ado_gym.orchestration.latency import DEFAULT_PROFILE, LatencyModel
    from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH, TerrainGMM
    from ado_gym.policies.sb3 import SHIPPED, SB3Selector
    from ado_gym.training.dataset import load_dataset

    def state(module):
        return {k: v.clone() for k, v in module.state_dict().items()}

    def arrays(obj, names):
        return {n: np.asarray(getattr(obj, n)) for n in names}

    def latency(path):
        m = LatencyModel(f"profile:{path}", ("M1", "M2", "M3"))
        values = [*m.nominal_s, m.perception_frame_s, *m.replay_s]
        assert all(math.isfinite(v) and v >= 0 for v in values)
        return None  # a flipped digit is a valid profile: checked, not compared

    return {
        "M2 weights (m2_residual.npz)": (M2_WEIGHTS, lambda p: state(BicycleResidual.load(p))),
        "M3 weights (m3_terrain.npz)": (M3_WEIGHTS, lambda p: state(TerrainNet.load(p))),
        "perception parameters (terrain_gmm.npz)": (
            DEFAULT_PARAMS_PATH,
            lambda p: arrays(
                TerrainGMM.load(p), ("feature_mean", "pca_components", "means", "weights")
            ),
        ),
        "competence map (.npz)": (
            os.path.join(fixtures, "cm.npz"),
            lambda p: arrays(CompetenceMap.load(p), ("E", "V", "E_k")),
        ),
        "latency profile (profile.json)": (DEFAULT_PROFILE, latency),
        "PPO selector (the shipped file)": (
            SHIPPED["ppo"],
            lambda p: state(SB3Selector("ppo", p).policy),
        ),
        "episode log (.npz)": (os.path.join(fixtures, "log.npz"), lambda p: read_log(p)[0]),
        "dataset (collect output)": (os.path.join(fixtures, "data.npz"), load_dataset),
    }


def _same(a, b) -> bool:
    import torch

    if a is None and b is None:
        return True
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    return np.array_equal(np.asarray(a), np.asarray(b))


def corruption_cases(fixtures: str) -> list[Case]:
    """Truncations and single-bit flips of every artefact: each must fail clearly or load
    exactly what the intact file holds."""
    cases = []
    for name, (path, load) in _artefacts(fixtures).items():
        with open(path, "rb") as fh:
            original = fh.read()
        reference = load(path)
        n = len(original)
        base = os.path.basename(path)
        cuts = sorted({0, 1, n // 8, n // 4, n // 2, 3 * n // 4, n - 22, n - 1})[:TRUNCATIONS]
        for cut in cuts:

            def run(folder, cut=cut, base=base, load=load, ref=reference, raw=original):
                return _same(load(_write(folder, base, raw[:cut])), ref)

            cases.append(
                Case(
                    f"Corrupt files: {name}", f"truncated to {cut} of {n} bytes", run, may_pass=True
                )
            )
        rng = np.random.default_rng(24)
        positions = np.unique(
            np.concatenate(
                [np.linspace(0, n - 1, FLIPS // 2).astype(int), rng.integers(0, n, FLIPS)]
            )
        )[:FLIPS]
        for pos in positions:
            bit = int(pos) % 8

            def run(
                folder, pos=int(pos), bit=bit, base=base, load=load, ref=reference, raw=original
            ):
                data = bytearray(raw)
                data[pos] ^= 1 << bit
                return _same(load(_write(folder, base, bytes(data))), ref)

            cases.append(
                Case(
                    f"Corrupt files: {name}", f"bit {bit} of byte {pos} flipped", run, may_pass=True
                )
            )
    return cases


# -- the catalogue -----------------------------------------------------------------------------


def crafted_cases(fixtures: str) -> list[Case]:
    """Hand-made bad files and values, grouped by input class."""
    import torch

    from ado_gym import io as aio
    from ado_gym.dynamics.m2_residual import M2_WEIGHTS, BicycleResidual
    from ado_gym.dynamics.weights import read_weights, weights_bytes
    from ado_gym.eval.adapt import adapt
    from ado_gym.eval.logs import read_log
    from ado_gym.orchestration.competence import CompetenceMap
    from ado_gym.orchestration.latency import LatencyModel
    from ado_gym.orchestration.profile import profile_models
    from ado_gym.perception.classifier import TerrainGMM
    from ado_gym.policies.base import make_selector
    from ado_gym.policies.sb3 import SHIPPED
    from ado_gym.sim.calibration import terrain_table
    from ado_gym.training.dataset import load_dataset

    cases: list[Case] = []

    def add(group, name, run, **kw):
        cases.append(Case(group, name, run, **kw))

    # 1. selector files: code planted in a policy file must never run
    g = "Selector files (untrusted code)"
    for spec_name, spec in (
        ("ppo:evil.zip (cloudpickle payload in SB3's data entry)", "ppo:{}"),
        ("ppo:path=evil.zip,trust=0", "ppo:path={},trust=0"),
        ("dqn:evil.zip", "dqn:{}"),
    ):
        marker = os.path.join(fixtures, f"ran-{len(cases)}")

        def run(folder, spec=spec, marker=marker):
            return make_selector(
                spec.format(evil_sb3_zip(os.path.join(folder, "evil.zip"), marker))
            )

        add(g, spec_name, run, marker=marker)
    marker = os.path.join(fixtures, "ran-described")
    add(
        g,
        "described zip whose policy.pth is a pickle payload",
        lambda f, m=marker: make_selector(
            "ppo:" + evil_described_zip(os.path.join(f, "evil.zip"), m)
        ),
        marker=marker,
    )
    marker = os.path.join(fixtures, "ran-resume")
    add(
        g,
        "compare resume check meets a log of ppo:evil.zip",
        lambda f, m=marker: _resume_with_evil(f, m),
        marker=marker,
    )
    add(g, "ppo:<directory>", lambda f: make_selector(f"ppo:{f}"))
    add(g, "ppo:missing.zip", lambda f: make_selector(f"ppo:{f}/missing.zip"))
    add(g, "ppo: a garbage file", lambda f: make_selector("ppo:" + _write(f, "g.zip", "junk")))
    add(g, "the shipped PPO file loaded as dqn", lambda f: make_selector("dqn:" + SHIPPED["ppo"]))
    add(g, "trust=2", lambda f: make_selector("ppo:trust=2"))
    add(g, "dqn (none ships)", lambda f: make_selector("dqn"))

    # 2. crafted weights, parameters, maps, profiles, datasets, logs
    g = "Corrupt files: crafted"
    tensors, header = read_weights(M2_WEIGHTS)

    def weights_file(folder, hdr=None, tens=None):
        model = BicycleResidual().mlp
        data = weights_bytes(model, {**header, **(hdr or {})})
        if tens is not None:
            arrays = {k: v.numpy() for k, v in tens.items()}
            arrays["__header__"] = np.array(json.dumps({**header, **(hdr or {})}))
            data = _npz(arrays)
        return BicycleResidual.load(_write(folder, "m2.npz", data))

    add(g, "weights header hidden=1e9", lambda f: weights_file(f, {"hidden": 1e9}))
    add(g, "weights header hidden='x'", lambda f: weights_file(f, {"hidden": "x"}))
    add(g, "weights header hidden=true", lambda f: weights_file(f, {"hidden": True}))
    add(
        g,
        "weights with a NaN",
        lambda f: weights_file(
            f, tens={**tensors, "net.0.bias": torch.full_like(tensors["net.0.bias"], float("nan"))}
        ),
    )
    add(g, "weights of the wrong shape", lambda f: weights_file(f, {"hidden": 32}))
    add(g, "weights file is a folder", lambda f: BicycleResidual.load(f))
    add(
        g,
        "weights header not JSON",
        lambda f: BicycleResidual.load(
            _write(f, "m2.npz", _npz({"__header__": np.array("{oops")}))
        ),
    )
    add(
        g,
        "perception parameters with an object array (would need pickle)",
        lambda f: TerrainGMM.load(_write(f, "p.npz", _object_npz())),
    )
    add(g, "perception parameters missing", lambda f: TerrainGMM.load(f"{f}/none.npz"))

    cm_path = os.path.join(fixtures, "cm.npz")

    def cm_variant(folder, **change):
        with np.load(cm_path) as d:
            arrays = {k: d[k] for k in d.files}
        for key, value in change.items():
            if value is None:
                arrays.pop(key)
            else:
                arrays[key] = value
        return CompetenceMap.load(_write(folder, "cm.npz", _npz(arrays)))

    add(g, "competence map without header", lambda f: cm_variant(f, header=None))
    add(
        g,
        "competence map header not an object",
        lambda f: cm_variant(f, header=np.array(json.dumps([1, 2]))),
    )
    add(
        g,
        "competence map header n_clusters='x'",
        lambda f: cm_variant(
            f,
            header=np.array(
                json.dumps(
                    {
                        "model_names": ["M1", "M2", "M3"],
                        "n_clusters": "x",
                        "eta": 0.05,
                        "min_weight": 0.5,
                    }
                )
            ),
        ),
    )
    add(g, "competence map E_k of the wrong shape", lambda f: cm_variant(f, E_k=np.zeros((3, 4))))
    add(g, "competence map with NaN", lambda f: cm_variant(f, E=np.array([0.1, np.nan, 0.2])))
    add(
        g,
        "competence map with a negative variance",
        lambda f: cm_variant(f, V=np.array([0.1, -1.0, 0.2])),
    )
    add(g, "competence map for other models", lambda f: CompetenceMap.load(cm_path, ("A", "B"), 5))

    def profile(folder, doc):
        path = _write(folder, "p.json", doc if isinstance(doc, str) else json.dumps(doc))
        return LatencyModel(f"profile:{path}", ("M1", "M2", "M3"))

    good = {
        "median_ms": {"M1": 1.0, "M2": 2.0, "M3": 3.0},
        "overhead_ms": {"perception_frame": 1.0, "replay": {"M1": 1, "M2": 1, "M3": 1}},
    }
    add(g, "latency profile not an object", lambda f: profile(f, [1, 2]))
    add(
        g,
        "latency profile without median_ms",
        lambda f: profile(f, {"overhead_ms": good["overhead_ms"]}),
    )
    add(
        g,
        "latency profile without M3",
        lambda f: profile(f, {**good, "median_ms": {"M1": 1.0, "M2": 2.0}}),
    )
    add(
        g,
        "latency profile with a negative latency",
        lambda f: profile(f, {**good, "median_ms": {"M1": -1.0, "M2": 2.0, "M3": 3.0}}),
    )
    add(g, "latency profile with NaN", lambda f: profile(f, json.dumps(good).replace("3.0", "NaN")))
    add(
        g,
        "latency profile with a string latency",
        lambda f: profile(f, {**good, "median_ms": {"M1": "1", "M2": 2.0, "M3": 3.0}}),
    )
    add(g, "latency profile empty", lambda f: profile(f, ""))
    add(g, "latency profile is a folder", lambda f: LatencyModel(f"profile:{f}", ("M1",)))

    data_path = os.path.join(fixtures, "data.npz")

    def train(folder, path):
        from ado_gym.training.train_models import train_models

        return train_models(
            path, os.path.join(folder, "w"), iters=1, ae_iters=1, m3_iters=1, progress=False
        )

    with open(data_path, "rb") as fh:
        data_bytes = fh.read()
    add(
        g,
        "train-models --data truncated",
        lambda f: train(f, _write(f, "d.npz", data_bytes[: len(data_bytes) // 2])),
    )
    flipped = bytearray(data_bytes)
    flipped[len(flipped) // 3] ^= 4
    add(
        g, "train-models --data bit-flipped", lambda f: train(f, _write(f, "d.npz", bytes(flipped)))
    )
    add(g, "train-models --data empty file", lambda f: train(f, _write(f, "d.npz", b"")))
    add(g, "train-models --data a directory", lambda f: train(f, f))
    add(
        g,
        "dataset without course_split",
        lambda f: load_dataset(
            _write(
                f,
                "d.npz",
                _npz({k: v for k, v in np.load(data_path).items() if k != "course_split"}),
            )
        ),
    )
    add(
        g,
        "dataset with 0 samples",
        lambda f: load_dataset(small_dataset(os.path.join(f, "d.npz"), samples=0)),
    )
    add(g, "log with NaN", lambda f: read_log(small_log(os.path.join(f, "l.npz"), nan=True)))
    add(
        g,
        "log of steps of different lengths",
        lambda f: read_log(
            _write(
                f,
                "l.npz",
                _npz({**dict(np.load(small_log(os.path.join(f, "a.npz")))), "reward": np.zeros(3)}),
            )
        ),
    )

    # 3. env configuration: refused at construction, before any world is built
    g = "Env configuration (EnvConfig)"
    for kw in (
        {"speed_limit_gain": float("nan")},
        {"speed_limit_gain": float("inf")},
        {"speed_limit_gain": -1},
        {"reward": 3},
        {"reward": "fast"},
        {"reward": {"time": -1}},
        {"reward": {"tim": 1}},
        {"latency": 5},
        {"latency": "fast"},
        {"latency": "profile:"},
        {"planner": 1},
        {"planner": "huge"},
        {"eta": 0},
        {"eta": 2},
        {"eta": float("nan")},
        {"window": 0},
        {"window": 1.5},
        {"window": 10**9},
        {"lam": 0},
        {"lam": 1.5},
        {"inactive_every": 0},
        {"inactive_every": 1.5},
        {"image_obs": "no"},
        {"image_obs": 1},
        {"max_seconds": "10"},
        {"max_seconds": float("inf")},
        {"max_seconds": 0},
        {"stuck_seconds": -1},
        {"decision_every": True},
        {"decision_every": 0},
        {"course": "moon"},
        {"perception": "lidar"},
        {"competence_prior": 5},
        {"save_competence": ""},
        {"colour": "red"},
    ):
        add(g, json.dumps(kw, default=str), lambda f, kw=kw: _env_config(**kw))
    add(g, "save_competence is a folder", lambda f: _env_config(save_competence=f))

    # 4. numbers and sizes the commands pass on
    g = "Counts and sizes (library checks)"
    add(g, "drive --seed -1", lambda f: _drive_seed(-1))
    add(g, "drive-table --episodes 0", lambda f: _drive_table(0))
    for px in (0, -5, 1e6):
        add(g, f"render-course --px-per-m {px:g}", lambda f, px=px: _render(px))
    add(g, "terrain-physics --seconds 0", lambda f: terrain_table(0))
    add(g, "collect --seconds -5", lambda f: _collect(f, -5))
    add(g, "collect --seconds nan", lambda f: _collect(f, float("nan")))
    add(g, "profile --repeats -5", lambda f: profile_models(repeats=-5))
    add(
        g,
        "train-perception --frames-per-drive 0",
        lambda f: _train_perception(f, frames_per_drive=0),
    )
    add(g, "train-perception --k 0 (before capture)", lambda f: _train_perception(f, k=0))
    add(
        g,
        'train-selector --hyperparams \'{"n_steps": "x"}\'',
        lambda f: _train_config(hyperparams={"n_steps": "x"}),
    )
    add(g, "train-selector --timesteps 0", lambda f: _train_config(timesteps=0))
    add(
        g,
        "train-selector --env-kwargs '{\"eta\": 5}'",
        lambda f: _train_config(env_kwargs={"eta": 5}),
    )
    add(g, "MPPIConfig samples 10**9", lambda f: _mppi(samples=10**9))
    add(g, "MPPIConfig sigma (nan, 1)", lambda f: _mppi(sigma=(float("nan"), 1.0)))
    add(g, "compare --episodes 0", lambda f: _compare(f, episodes=0))
    add(
        g,
        'compare --env-kwargs \'{"max_seconds": "10"}\'',
        lambda f: _compare(f, env_kwargs={"max_seconds": "10"}),
    )
    add(g, "selector ado-proactive:gamma=nan", lambda f: make_selector("ado-proactive:gamma=nan"))
    add(g, "selector ucb1:c=-1", lambda f: make_selector("ucb1:c=-1"))

    # 5. outputs checked before the work
    g = "Output paths (library checks)"
    add(g, "compare --out a file", lambda f: _compare(f, out=_write(f, "x", "")))
    add(
        g,
        "adapt --out a file",
        lambda f: adapt("ADOOffroadFast-v0", _write(f, "x", ""), episodes=1),
    )
    add(g, "collect --out a folder", lambda f: _collect(f, 1.0, out=f))
    add(
        g,
        "collect --out inside a file",
        lambda f: _collect(f, 1.0, out=os.path.join(_write(f, "x", ""), "d.npz")),
    )
    add(
        g,
        "install weights into a folder holding other files",
        lambda f: _write(f, "mine.txt", "keep") and aio.install_folder(f, {"a.npz": b"1"}),
    )
    add(
        g,
        "a file name longer than the file system allows",
        lambda f: aio.atomic_write_text(os.path.join(f, "n" * 300), "x"),
    )

    # 6. data safety: runs that must not mix or lose data
    g = "Concurrent runs and leftovers"
    add(g, "second run on a locked --out folder", _second_lock)
    add(g, "lock left by a killed run is taken over", _stale_lock, may_pass=True)
    add(g, "temp files of a killed writer are removed", _stale_temps, may_pass=True)
    add(g, "a 250-character file name (temp name within limits)", _long_name, may_pass=True)
    add(g, "interrupted install keeps the old set", _interrupted_install, may_pass=True)
    add(g, "collect resume after --seconds changed re-records", _collect_resume, may_pass=True)

    # 7. actions and reset options
    g = "Actions and reset options"
    for action in (
        -1,
        3,
        1.5,
        "1",
        None,
        True,
        np.array([0, 1]),
        np.array([[1]]),
        [1],
        np.float64(2.5),
        float("nan"),
        float("inf"),
        10**20,
        np.array(["a"]),
    ):
        add(g, f"step({action!r})", lambda f, a=action: _check_action(a))
    for name, options in (
        ("reset(options='fast')", "fast"),
        ("reset(options={'seed': 1})", {"seed": 1}),
    ):
        add(g, name, lambda f, o=options: _env().reset(options=o))
    add(
        g,
        "reset(options={'competence_prior': missing file})",
        lambda f: _env().reset(options={"competence_prior": os.path.join(f, "none.npz")}),
    )
    add(
        g,
        "reset(options={'competence_prior': a log file})",
        lambda f: _env().reset(options={"competence_prior": os.path.join(fixtures, "log.npz")}),
    )
    return cases


_ENV = []


def _env():
    """One env for the reset cases (they fail before any world is built)."""
    if not _ENV:
        from ado_gym.envs.ado_offroad import ADOOffroadEnv

        _ENV.append(ADOOffroadEnv(course="flat", planner="fast", perception="privileged"))
    return _ENV[0]


def _object_npz() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, weights=np.array([{"x": 1}, None], dtype=object), __header__=np.array("{}"))
    return buf.getvalue()


def _check_action(action):
    from ado_gym.envs.ado_offroad import ADOOffroadEnv

    stub = ADOOffroadEnv.__new__(ADOOffroadEnv)  # the action check needs no world
    stub.n, stub.model_names = 3, ("M1", "M2", "M3")
    stub.budgets = stub.reference_budget = None
    return stub._check_action(action)


def _drive_seed(seed):
    from ado_gym.eval.drive import drive_episode

    return drive_episode("flat", "M1", seed=seed, planner="fast", perception="privileged")


def _drive_table(seeds):
    from ado_gym.eval.drive import drive_table

    return drive_table(["flat"], ["M1"], seeds, "fast", "privileged", workers=1)


def _render(px):
    from ado_gym.terrain.courses import make_course
    from ado_gym.terrain.render import TopDownView

    return TopDownView(make_course("flat"), px_per_m=px)


def _collect(folder, seconds, out=None):
    from ado_gym.training.collect import Episode, collect

    return collect(
        out or os.path.join(folder, "d.npz"),
        [Episode("flat", None, "train", 0, seconds)],
        workers=1,
        progress=False,
    )


def _train_perception(folder, **kw):
    from ado_gym.training.train_perception import train_perception

    return train_perception(os.path.join(folder, "p", "gmm.npz"), progress=False, **kw)


def _train_config(**kw):
    from ado_gym.training.train_selector import TrainConfig

    return TrainConfig(**kw)


def _mppi(**kw):
    from ado_gym.planning.mppi import MPPIConfig

    return MPPIConfig(**kw)


def _compare(folder, out=None, episodes=1, env_kwargs=None):
    from ado_gym.eval.compare import compare

    return compare(
        "ADOOffroadFast-v0",
        ["fixed-m1"],
        episodes,
        out or os.path.join(folder, "o"),
        workers=1,
        env_kwargs=env_kwargs or {"max_seconds": 1.0},
        progress=False,
    )


def _resume_with_evil(folder, marker):
    from ado_gym.eval import batch

    evil = evil_sb3_zip(os.path.join(folder, "evil.zip"), marker)
    spec = f"ppo:{evil}"
    job = batch.plan_jobs("ADOOffroadFast-v0", [spec], [0], os.path.join(folder, "out"))[0]
    os.makedirs(os.path.dirname(job.path))
    small_log(job.path)
    arrays = dict(np.load(job.path))
    meta = json.loads(str(arrays.pop("meta")))
    meta.update(selector=spec, selector_identity="x")
    from ado_gym.eval.logs import write_log

    write_log(job.path, arrays, meta)
    return batch.run_jobs([job], workers=1, progress=False)


def _second_lock(folder):
    from ado_gym.io import FolderLock

    code = (
        "import sys, time; from ado_gym.io import FolderLock; "
        "l = FolderLock(sys.argv[1]).acquire(); print('locked', flush=True); time.sleep(30)"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code, folder], stdout=subprocess.PIPE, text=True
    )
    try:
        holder.stdout.readline()
        with FolderLock(folder, "ado-gym compare"):
            return "second lock acquired"
    finally:
        holder.kill()
        holder.wait()


def _stale_lock(folder):
    from ado_gym.io import LOCK_NAME, FolderLock

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    _write(folder, LOCK_NAME, f"{dead.pid} 2020-01-01T00:00:00\n")
    with FolderLock(folder):
        return open(os.path.join(folder, LOCK_NAME)).read().split()[0] == str(os.getpid())


def _stale_temps(folder):
    from ado_gym.io import clean_stale_temps

    old = _write(folder, ".tmp-abcd1234-log.npz", b"half")
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    fresh = _write(folder, ".tmp-efgh5678-log.npz", b"busy")
    clean_stale_temps(folder)
    return not os.path.exists(old) and os.path.exists(fresh)


def _long_name(folder):
    from ado_gym.io import atomic_write_text

    path = os.path.join(folder, "n" * 246 + ".json")
    atomic_write_text(path, "{}")
    return open(path).read() == "{}" and os.listdir(folder) == [os.path.basename(path)]


def _interrupted_install(folder):
    from ado_gym import io as aio

    dest = os.path.join(folder, "weights")
    aio.install_folder(dest, {"a.npz": b"old-a", "b.npz": b"old-b"})

    class Stop(Exception):
        pass

    real = os.fsync
    calls = []

    def failing(fd):  # dies after the first new file is flushed
        calls.append(fd)
        if len(calls) == 2:
            raise Stop()
        return real(fd)

    os.fsync = failing
    try:
        aio.install_folder(dest, {"a.npz": b"new-a", "b.npz": b"new-b"})
    except Stop:
        pass
    finally:
        os.fsync = real
    kept = {n: open(os.path.join(dest, n), "rb").read() for n in sorted(os.listdir(dest))}
    leftovers = [n for n in os.listdir(folder) if n != "weights"]
    return kept == {"a.npz": b"old-a", "b.npz": b"old-b"} and not leftovers


def _collect_resume(folder):
    from ado_gym.training import collect as c

    out = os.path.join(folder, "d.npz")
    first = c.collect(out, [c.Episode("flat", None, "train", 0, 0.2)], workers=1, progress=False)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        second = c.collect(
            out, [c.Episode("flat", None, "train", 0, 0.4)], workers=1, progress=False
        )
    return second["samples"] > first["samples"] and "recording it again" in err.getvalue()


# -- signals to running batches ----------------------------------------------------------------


def sleepy(i: int) -> int:
    """A pool task that outlasts the test (module-level: workers import it)."""
    time.sleep(60)
    return i


POOL_CHILD = (
    "import sys; sys.path.insert(0, {bench!r}); import bad_inputs; "
    "from ado_gym.workers import run_pool\n"
    "try:\n    run_pool(bad_inputs.sleepy, range(6), 2, what='test run')\n"
    "except Exception as e:\n    print('error:', e, file=sys.stderr); "
    "sys.exit(getattr(e, 'exit_code', 2))"
)


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(x) for x in fh.read().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return not any(line.startswith("State:") and "Z" in line for line in fh)
    except OSError:
        return False


def _fresh_sigint() -> None:
    """In the child before exec: SIGINT unblocked and handled by default (both inherited)."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def signal_run(
    argv: list[str],
    sig: int,
    workers: int = 2,
    group: bool = False,
    settle_s: float = 0.0,
    timeout_s: float = 120.0,
) -> dict:
    """Start ``argv``, wait until it has ``workers`` pool workers and ``settle_s`` more, send
    ``sig`` to it (or to its process group, as Ctrl-C in a terminal does), and report what
    happened.

    Returns:
        ``{"rc", "stderr", "workers", "orphans"}``: orphans are worker pids still running.
    """
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        argv,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
        env=env,
        cwd=ROOT,
        # as from a terminal: SIGINT unblocked and at its default, whatever the calling
        # process (a test runner, a pool's parent) has done to its own mask and handlers
        preexec_fn=_fresh_sigint,
    )
    deadline = time.time() + timeout_s
    pool = []
    while time.time() < deadline and proc.poll() is None:
        pool = [k for k in _children(proc.pid) if b"spawn_main" in _cmdline(k)]
        if len(pool) >= workers:
            break
        time.sleep(0.1)
    time.sleep(settle_s)  # let the workers get into their tasks (imports, building envs)
    kids = _children(proc.pid)
    if sig == signal.SIGKILL or not group:
        os.kill(proc.pid, sig)
    else:
        os.killpg(proc.pid, sig)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    time.sleep(0.5 if sig != signal.SIGKILL else 2.0)
    orphans = [k for k in kids if _alive(k)]
    for k in orphans:  # leave nothing behind even when the check fails
        with contextlib.suppress(OSError):
            os.kill(k, signal.SIGKILL)
    return {"rc": proc.returncode, "stderr": err, "workers": len(pool), "orphans": orphans}


def _cmdline(pid: int) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read()
    except OSError:
        return b""


def _signal_case(
    argv_of: Callable[[str], list[str]], sig: int, group: bool = False, settle_s: float = 0.0
):
    from ado_gym.errors import AdoGymError

    def run(folder):
        r = signal_run(argv_of(folder), sig, group=group, settle_s=settle_s)
        # what the user reads, progress bars aside
        lines = [ln for ln in r["stderr"].splitlines() if ln.strip() and "%|" not in ln]
        problems = []
        if r["workers"] < 2:
            problems.append(f"only {r['workers']} workers started")
        if r["orphans"]:
            problems.append(f"orphaned workers {r['orphans']}")
        if sig != signal.SIGKILL and r["rc"] != 128 + sig:
            problems.append(f"exit status {r['rc']}, not {128 + sig} (128 + the signal)")
        if sig != signal.SIGKILL and ("Traceback" in r["stderr"] or len(lines) != 1):
            problems.append(f"stderr is not one error line: {r['stderr'][-300:]!r}")
        if problems:
            raise RuntimeError("; ".join(problems))
        # a clean stop: classified as the one-line error the user saw
        raise AdoGymError(lines[0] if lines else f"killed (exit {r['rc']}), no orphans")

    return run


def signal_cases() -> list[Case]:
    g = "Signals to batch runs (no orphans)"
    bench = os.path.dirname(os.path.abspath(__file__))

    def pool_argv(folder):
        return [sys.executable, "-c", POOL_CHILD.format(bench=bench)]

    def compare_argv(folder):
        return [
            sys.executable,
            "-m",
            "ado_gym.cli",
            "compare",
            "--env",
            "ADOOffroadFast-v0",
            "--selectors",
            "fixed-m1",
            "fixed-m2",
            "--episodes",
            "1",
            "--workers",
            "2",
            "--out",
            os.path.join(folder, "cmp"),
            "--env-kwargs",
            '{"max_seconds": 60}',
        ]

    def collect_argv(folder):
        return [
            sys.executable,
            "-m",
            "ado_gym.cli",
            "collect",
            "--data",
            os.path.join(folder, "d.npz"),
            "--train-courses",
            "8",
            "--heldout-courses",
            "0",
            "--named-repeats",
            "0",
            "--seconds",
            "60",
            "--workers",
            "2",
        ]

    def drive_table_argv(folder):
        return [
            sys.executable,
            "-m",
            "ado_gym.cli",
            "drive-table",
            "--courses",
            "flat",
            "--selectors",
            "M1",
            "M2",
            "--episodes",
            "2",
            "--workers",
            "2",
            "--env",
            "ADOOffroadFast-v0",
        ]

    return [
        Case(g, "SIGTERM to the parent of a worker pool", _signal_case(pool_argv, signal.SIGTERM)),
        Case(
            g,
            "SIGINT to the process group (Ctrl-C)",
            _signal_case(pool_argv, signal.SIGINT, group=True),
        ),
        Case(
            g,
            "SIGKILL to the parent (workers die with it)",
            _signal_case(pool_argv, signal.SIGKILL),
        ),
        Case(
            g,
            "SIGTERM to `ado-gym compare --workers 2` mid-episode",
            _signal_case(compare_argv, signal.SIGTERM, settle_s=3.0),
        ),
        Case(
            g,
            "Ctrl-C to `ado-gym collect --workers 2` mid-episode",
            _signal_case(collect_argv, signal.SIGINT, group=True, settle_s=2.0),
        ),
        Case(
            g,
            "SIGTERM to `ado-gym drive-table --workers 2` mid-episode",
            _signal_case(drive_table_argv, signal.SIGTERM, settle_s=3.0),
        ),
    ]


def make_fixtures(fixtures: str) -> None:
    """The files the cases damage that do not ship: a competence map, a log, a dataset."""
    os.makedirs(fixtures, exist_ok=True)
    competence_map_file(os.path.join(fixtures, "cm.npz"))
    small_log(os.path.join(fixtures, "log.npz"))
    small_dataset(os.path.join(fixtures, "data.npz"))


class _WorkStarted(BaseException):
    """Raised by a command's work function: the bad option was not refused first."""


def run_cli(argv: list[str], work: tuple[str, ...] = ()) -> tuple[int, str]:
    """Run ``ado-gym ARGV`` in this process; returns (exit status, stderr).

    Args:
        work: ``module:function`` the command would run; if it is called, the option was
            checked after the work started (``RuntimeError``, a failure even if an error
            follows).
    """
    import importlib

    from ado_gym.cli import main

    def stand_in(real):
        @functools.wraps(real)  # the CLI reads option defaults from the signature
        def started(*a, **k):
            raise _WorkStarted()

        return started

    saved = []
    for target in work:
        mod, attr = target.split(":")
        module = importlib.import_module(mod)
        saved.append((module, attr, getattr(module, attr)))
        setattr(module, attr, stand_in(getattr(module, attr)))
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse refuses an option while parsing
                rc = exc.code
    except _WorkStarted:
        raise RuntimeError("the work started before the bad option was refused") from None
    finally:
        for module, attr, real in saved:
            setattr(module, attr, real)
    return rc, err.getvalue()


def _cli(argv: list[str], work: tuple[str, ...] = ()):
    """Run ``ado-gym ARGV`` in this process (``run_cli``); a one-line error with status 2
    is a clear error (raised as ``AdoGymError``), anything else a ``RuntimeError``."""
    from ado_gym.errors import AdoGymError

    rc, err = run_cli(argv, work)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if rc == 2 and len(lines) == 1:
        raise AdoGymError(lines[0])
    raise RuntimeError(f"exit status {rc}, stderr {err[-300:]!r}")


def cli_cases(fixtures: str) -> list[Case]:
    """The same bad inputs through ``ado-gym`` itself: one line on stderr, exit status 2."""
    g = "Command line (ado-gym ...)"
    log = os.path.join(fixtures, "log.npz")
    rows = [
        ("drive --seed -1", ["drive", "--seed", "-1", "--planner", "fast"], ()),
        ("drive --selector ppo:<directory>", ["drive", "--selector", "ppo:{f}"], ()),
        (
            "drive --picture <directory>",
            ["drive", "--picture", "{f}", "--planner", "fast"],
            ("ado_gym.eval.drive:drive_episode",),
        ),
        ("drive-table --episodes 0", ["drive-table", "--episodes", "0"], ()),
        (
            "drive-table --json-file <directory>",
            ["drive-table", "--json-file", "{f}"],
            ("ado_gym.eval.drive:drive_table",),
        ),
        (
            "render-course testbed --px-per-m 1e6",
            ["render-course", "testbed", "--px-per-m", "1e6", "--picture", "{f}/c.png"],
            (),
        ),
        ("terrain-physics --seconds 0", ["terrain-physics", "--seconds", "0"], ()),
        ("collect --seconds -5", ["collect", "--seconds", "-5", "--data", "{f}/d.npz"], ()),
        (
            "collect --data <directory>",
            ["collect", "--data", "{f}", "--seconds", "1"],
            ("ado_gym.training.collect:run_episode",),
        ),
        (
            "train-models --data <directory>",
            ["train-models", "--data", "{f}", "--out", "{f}/w"],
            (),
        ),
        (
            "train-models --out <a file>",
            ["train-models", "--data", "{data}", "--out", "{data}"],
            ("ado_gym.training.train_models:train_m2",),
        ),
        (
            "eval-models --data <directory>",
            ["eval-models", "--data", "{f}"],
            (),
        ),
        (
            "train-perception --frames-per-drive 0",
            ["train-perception", "--frames-per-drive", "0", "--params", "{f}/p/g.npz"],
            ("ado_gym.training.train_perception:collect_images",),
        ),
        (
            "train-perception --params <directory>",
            ["train-perception", "--params", "{f}"],
            ("ado_gym.training.train_perception:collect_images",),
        ),
        ("profile --repeats -5", ["profile", "--repeats", "-5", "--json-file", "{f}/p.json"], ()),
        (
            "profile --json-file <directory>",
            ["profile", "--json-file", "{f}"],
            ("ado_gym.orchestration.profile:profile_models",),
        ),
        (
            "compare --out <a file>",
            ["compare", "--out", "{data}"],
            ("ado_gym.eval.batch:run_jobs",),
        ),
        (
            'compare --env-kwargs \'{"max_seconds": "10"}\'',
            ["compare", "--out", "{f}/c", "--env-kwargs", '{"max_seconds": "10"}'],
            ("ado_gym.eval.batch:run_jobs",),
        ),
        (
            "compare --selectors ppo:evil.zip",
            ["compare", "--out", "{f}/c", "--selectors", "ppo:{evil}"],
            ("ado_gym.eval.batch:run_jobs",),
        ),
        (
            "adapt --out <a file>",
            ["adapt", "--out", "{data}"],
            ("ado_gym.eval.batch:run_jobs",),
        ),
        (
            "sweep LOG --out <a file>",
            ["sweep", log, "--out", "{data}"],
            ("ado_gym.eval.sweep:run_sweep",),
        ),
        ("report <a file>", ["report", "{data}"], ()),
        (
            'train-selector --hyperparams \'{"n_steps": "x"}\'',
            ["train-selector", "--hyperparams", '{"n_steps": "x"}', "--out", "{f}/r"],
            (),
        ),
        (
            "train-selector --out <a file>",
            ["train-selector", "--out", "{data}"],
            ("ado_gym.training.train_selector:_vec_env",),
        ),
    ]
    # counts, sizes and option combinations refused while parsing, before any work
    tm, tp = "ado_gym.training.train_models:train_models", "ado_gym.training.train_perception"
    rows += [
        (
            "drive --seed 2**32",
            ["drive", "--seed", str(2**32)],
            ("ado_gym.eval.drive:drive_episode",),
        ),
        ("drive-table --first-seed -1", ["drive-table", "--first-seed", "-1"], ()),
        ("render-course testbed --px-per-m 0", ["render-course", "testbed", "--px-per-m", "0"], ()),
        (
            "terrain-physics --seconds 1e4",
            ["terrain-physics", "--seconds", "1e4"],
            ("ado_gym.sim.calibration:terrain_table",),
        ),
        ("collect --seconds inf", ["collect", "--seconds", "inf", "--data", "{f}/d.npz"], ()),
        ("collect --train-courses -1", ["collect", "--train-courses", "-1"], ()),
        (
            "profile --repeats 20000",
            ["profile", "--repeats", "20000", "--json-file", "{f}/p.json"],
            ("ado_gym.orchestration.profile:profile_models",),
        ),
        ("train-perception --k 0", ["train-perception", "--k", "0"], (f"{tp}:collect_images",)),
        ("compare --episodes 0", ["compare", "--episodes", "0", "--out", "{f}/c"], ()),
        ("adapt --workers 0", ["adapt", "--workers", "0", "--out", "{f}/a"], ()),
        ("train-selector --n-envs 0", ["train-selector", "--n-envs", "0", "--out", "{f}/r"], ()),
        (
            "train-selector --eval-episodes 0 (evaluations on)",
            ["train-selector", "--eval-episodes", "0", "--out", "{f}/r"],
            ("ado_gym.training.train_selector:train_selector",),
        ),
        (
            "train-models --out DIR --install",
            ["train-models", "--data", "{data}", "--out", "{f}/w", "--install"],
            (tm,),
        ),
        (
            "eval-models --json-file <directory>",
            ["eval-models", "--data", "{data}", "--json-file", "{f}"],
            ("ado_gym.training.train_models:heldout_accuracy",),
        ),
        (
            "learning-curve RUN --picture <directory>",
            ["learning-curve", "{f}", "--picture", "{f}"],
            ("ado_gym.training.train_selector:plot_learning_curve",),
        ),
    ]
    cases = []
    for name, argv, work in rows:

        def run(folder, argv=argv, work=work):
            marker = os.path.join(folder, "ran")
            values = {
                "f": folder,
                "data": small_dataset(os.path.join(folder, "d.npz")),
                "evil": evil_sb3_zip(os.path.join(folder, "evil.zip"), marker),
            }
            for key, value in values.items():
                argv = [a.replace("{" + key + "}", value) for a in argv]
            return _cli(argv, work)

        cases.append(Case(g, name, run))
    return cases


#: Nesting of the deep-JSON cases: far beyond ``artifacts.MAX_JSON_DEPTH`` and Python's
#: recursion limit (``json.loads`` of it raises RecursionError).
DEEP = 100_000
#: Longest a case may take before it counts as a hang (a FIFO opened for reading blocks).
HANG_S = 20


def _deep_json() -> str:
    return "[" * DEEP + "]" * DEEP


def _logs(folder: str, meta: dict | None = None, deep: bool = False) -> str:
    """A folder ``logs/`` holding one small log whose meta has ``meta`` replaced (or, with
    ``deep``, a meta JSON text nested ``DEEP`` levels)."""
    logs = os.path.join(folder, "logs")
    os.makedirs(logs, exist_ok=True)
    path = small_log(os.path.join(logs, "seed_000.npz"), meta=meta)
    if deep:
        with np.load(path) as d:
            arrays = {k: d[k] for k in d.files if k != "meta"}
        np.savez(path, meta=np.asarray('{"metrics": {}, "x": ' + _deep_json() + "}"), **arrays)
    return logs


def _copy_dataset(folder: str, change=None, deep: bool = False) -> str:
    """A copy of the shipped dataset's folder with its metadata's ado-gym block changed."""
    from ado_gym.envs.dataset_reader import METADATA_KEY, resolve_dataset

    src = os.path.dirname(resolve_dataset(None))
    dest = os.path.join(folder, "dataset")
    shutil.copytree(src, dest)
    meta_path = os.path.join(dest, "data", "metadata.json")
    if deep:
        text = _deep_json()
    else:
        with open(meta_path) as fh:
            doc = json.load(fh)
        doc[METADATA_KEY].update(change or {})
        text = json.dumps(doc)  # allow_nan: Infinity is what a crafted file would hold
    with open(meta_path, "w") as fh:
        fh.write(text)
    return dest


@contextlib.contextmanager
def _hang_limit(seconds: float = HANG_S):
    """SIGALRM after ``seconds``: a call that blocks (a FIFO read) ends as a traceback."""

    def expire(*_):
        raise TimeoutError(f"hung for more than {seconds:g} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _special_file(folder: str, name: str) -> str:
    """A character device (a copy of /dev/null's node, as root) or else a FIFO: a path that
    exists and is not a regular file."""
    path = os.path.join(folder, name)
    try:
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    except (PermissionError, OSError):
        os.mkfifo(path)
    return path


def _still_special(path: str) -> None:
    """Raise unless ``path`` is still the device or FIFO ``_special_file`` made."""
    if stat.S_ISREG(os.lstat(path).st_mode):
        raise RuntimeError(f"{path} was replaced by a regular file")


@contextlib.contextmanager
def _disk_full_after(budget: int):
    """Every file Python opens for writing (``open``, ``os.fdopen``, ``os.write``) fails with
    ENOSPC once ``budget`` bytes were written in all: a full disk, without one. The files
    are real ``io`` buffers (torch and zipfile check the type); writes from C libraries
    (HDF5) are not counted."""
    import builtins
    import errno

    real_open, real_fdopen, real_write = builtins.open, os.fdopen, os.write
    used = [0]

    def spend(n: int) -> None:
        used[0] += n
        if used[0] > budget:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    class FullWriter(io.BufferedWriter):
        def write(self, data):
            spend(len(data))
            return super().write(data)

    class FullRandom(io.BufferedRandom):
        def write(self, data):
            spend(len(data))
            return super().write(data)

    def wrap(raw, mode, encoding=None, errors=None, newline=None):
        buf = (FullRandom if "+" in mode or "r" in mode else FullWriter)(raw)
        if "b" in mode:
            return buf
        return io.TextIOWrapper(buf, encoding=encoding, errors=errors, newline=newline)

    def writing(mode) -> bool:
        return any(c in str(mode) for c in "wax+")

    def raw_mode(mode: str) -> str:
        return mode.replace("t", "").replace("b", "") + "b"

    def full_open(file, mode="r", buffering=-1, encoding=None, errors=None, newline=None, **kw):
        if not writing(mode) or buffering == 0:
            return real_open(file, mode, buffering, encoding, errors, newline, **kw)
        raw = real_open(file, raw_mode(mode), 0, **kw)
        return wrap(raw, mode, encoding, errors, newline)

    def full_fdopen(fd, mode="r", buffering=-1, encoding=None, errors=None, newline=None, **kw):
        if not writing(mode) or buffering == 0:
            return real_fdopen(fd, mode, buffering, encoding, errors, newline, **kw)
        raw = real_fdopen(fd, raw_mode(mode), 0, **kw)
        return wrap(raw, mode, encoding, errors, newline)

    def full_write(fd, data):
        spend(len(data))
        return real_write(fd, data)

    builtins.open, os.fdopen, os.write, io.open = full_open, full_fdopen, full_write, full_open
    try:
        yield
    finally:
        builtins.open, os.fdopen, os.write, io.open = real_open, real_fdopen, real_write, real_open


def _nothing_half_written(out: str, before: set[str]) -> None:
    """Raise if ``out`` holds files a failed run left (anything not in ``before``)."""
    from ado_gym.io import LOCK_NAME

    if not os.path.exists(out):
        return
    left = []
    for root, _, files in os.walk(out):
        for name in files:
            path = os.path.relpath(os.path.join(root, name), out)
            if name != LOCK_NAME and path not in before:
                left.append(path)
    if left:
        raise RuntimeError(f"the failed run left {sorted(left)[:5]} in {out}")


def _full_disk(prepare: Callable[[str], object], run: Callable, budget: int):
    """A case: ``run(folder, prepare(folder))`` with the disk full after ``budget`` bytes
    must end in one ``AdoGymError`` naming the disk and leave nothing in ``folder/out``."""

    def case(folder):
        from ado_gym.errors import AdoGymError

        given = prepare(folder)
        out = os.path.join(folder, "out")
        try:
            with _disk_full_after(budget):
                run(folder, given)
        except AdoGymError as exc:
            if "No space left" not in str(exc) or "disk" not in str(exc):
                raise RuntimeError(f"the error does not name the full disk: {exc}") from None
            _nothing_half_written(out, set())
            raise
        raise RuntimeError("the run ended normally on a full disk")

    return case


def _bomb_zip(path: str, net_arch=None, description_bytes: int = 0) -> str:
    """A described PPO zip whose description declares ``net_arch`` (before any weights are
    read, building it would allocate them), or whose description entry is
    ``description_bytes`` of padding, written in chunks (the file stays small)."""
    from ado_gym.policies.policy_file import DESCRIPTION, WEIGHTS
    from ado_gym.policies.sb3 import SHIPPED

    with zipfile.ZipFile(SHIPPED["ppo"]) as zf:
        desc = json.loads(zf.read(DESCRIPTION))
        weights = zf.read(WEIGHTS)
    if net_arch is not None:
        desc["policy_kwargs"] = {"net_arch": net_arch}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        if description_bytes:
            with zf.open(DESCRIPTION, "w", force_zip64=True) as fh:
                text = json.dumps(desc).encode()
                fh.write(text[:-1] + b', "pad": "')
                chunk = b" " * (1 << 20)
                for _ in range(description_bytes >> 20):
                    fh.write(chunk)
                fh.write(b'"}')
        else:
            zf.writestr(DESCRIPTION, json.dumps(desc))
        zf.writestr(WEIGHTS, weights)
    return path


def _fit_prior(folder: str, logs: str):
    from ado_gym.eval.prior import fit_prior

    prior, _ = fit_prior([logs])
    prior.save(os.path.join(folder, "p.npz"))


def issue_cases(fixtures: str) -> list[Case]:
    """The bad inputs of issue 37: log metadata of the wrong JSON type or depth in every
    command reading logs, absurd counts, FIFOs and devices where files are expected or
    written, full disks, two runs on one output folder, resource bombs in selector zips."""
    from ado_gym.eval.switches import switch_points
    from ado_gym.io import FolderLock, atomic_write_bytes
    from ado_gym.orchestration.competence import CompetenceMap
    from ado_gym.policies.base import make_selector

    cases: list[Case] = []

    def add(group, name, run, **kw):
        cases.append(Case(group, name, run, **kw))

    # 1. log metadata of the wrong type or depth, in every command that reads logs
    g = "Log metadata (ope, stats, switch-points, fit-prior, dataset)"
    commands = {
        "ope": lambda logs, f: ["ope", logs, "--out", f"{f}/o"],
        "stats": lambda logs, f: ["stats", logs, "--out", f"{f}/s"],
        "switch-points": lambda logs, f: ["switch-points", logs, "--out", f"{f}/w"],
        "fit-prior": lambda logs, f: ["fit-prior", logs, "--out", f"{f}/p.npz"],
        "dataset": lambda logs, f: ["dataset", logs, "--out", f"{f}/d", "--id", "ado-gym/t/x-v0"],
    }
    variants = {
        "meta.metrics a list": ({"metrics": [1, 2]}, False),
        "meta.env_kwargs a list": ({"env_kwargs": [1]}, False),
        "no meta.selector": ({"selector": ...}, False),
        f"meta nested {DEEP} deep": (None, True),
    }
    for variant, (meta, deep) in variants.items():
        for command, argv in commands.items():

            def run(f, meta=meta, deep=deep, argv=argv):
                return _cli(argv(_logs(f, meta, deep), f))

            add(g, f"{command} LOGS: {variant}", run)

    # 2. other files: nesting and numbers
    g = "JSON depth and numbers in files"

    def deep_sweep(f):
        path = _write(f, "sweep.json", _deep_json())
        return make_selector(f"ado-proactive:from={path}")

    add(g, f"sweep.json nested {DEEP} deep (ado-proactive:from=)", deep_sweep)
    add(
        g,
        f"Minari metadata.json nested {DEEP} deep (ope --dataset)",
        lambda f: _cli(
            ["ope", _logs(f), "--dataset", _copy_dataset(f, deep=True), "--out", f"{f}/o"]
        ),
    )
    for value in (float("inf"), 10**9):
        add(
            g,
            f"dataset ado_gym block n_clusters={value:g} (ope --dataset)",
            lambda f, v=value: _cli(
                [
                    "ope",
                    _logs(f),
                    "--dataset",
                    _copy_dataset(f, {"n_clusters": v}),
                    "--out",
                    f"{f}/o",
                ]
            ),
        )

    def report_deep_sweep(f):
        from ado_gym.eval.report import build_report

        _write(f, "sweep.json", _deep_json())
        return build_report(f)

    def seeds_file(f, text):
        from ado_gym.eval.curves import read_seeds

        _write(f, "seeds.json", text)
        return read_seeds(f)

    def seed_config(f, text):
        from ado_gym.training.seeds import finished, seed_dir

        os.makedirs(seed_dir(f, 0))
        _write(seed_dir(f, 0), "config.json", text)
        return finished(f, 0)

    def monitor_row(f):
        from ado_gym.training.train_selector import monitor_episodes

        os.makedirs(os.path.join(f, "monitor"))
        _write(f, "monitor/0.monitor.csv", "#{}\nr,l,t\n1.0,x,2\n")
        return monitor_episodes(f)

    def evaluations(f):
        from ado_gym.training.train_selector import _evaluations

        os.makedirs(os.path.join(f, "eval"))
        _write(f, "eval/evaluations.npz", _npz({"timesteps": np.arange(3)})[:-30])
        return _evaluations(f)

    add(g, f"report: a sweep.json nested {DEEP} deep", report_deep_sweep)
    add(g, "learning-curve: seeds.json with seeds a list", lambda f: seeds_file(f, '{"seeds": []}'))
    add(g, f"learning-curve: seeds.json nested {DEEP} deep", lambda f: seeds_file(f, _deep_json()))
    add(
        g,
        "train-selector --seeds resume: a seed's config.json a list",
        lambda f: seed_config(f, "[1]"),
    )
    add(g, "learning-curve: a monitor row that is not numbers", monitor_row)
    add(g, "learning-curve: evaluations.npz truncated", evaluations)

    # 3. absurd counts, refused before any work
    g = "Huge and infinite counts"
    add(
        g,
        "compare --episodes 1000000000",
        lambda f: _cli(
            ["compare", "--episodes", "1000000000", "--out", f"{f}/c"],
            ("ado_gym.eval.batch:run_jobs",),
        ),
    )
    add(
        g,
        "stats --reps 1000000000",
        lambda f: _cli(["stats", _logs(f), "--reps", "1000000000", "--out", f"{f}/s"]),
    )
    add(
        g,
        "collect --seconds 1e308",
        lambda f: _cli(
            ["collect", "--seconds", "1e308", "--out", f"{f}/d.npz"],
            ("ado_gym.training.collect:run_episode",),
        ),
    )
    add(g, "compare(episodes=10**9) (library)", lambda f: _compare(f, episodes=10**9))
    add(g, "collect(seconds=1e308) (library)", lambda f: _collect(f, 1e308))

    def stats_reps(f):
        from ado_gym.eval.stats import metas_of_run, write_stats

        metas, env_id = metas_of_run(_logs(f))
        return write_stats(metas, f"{f}/s", env_id, None, 10**9, 0)

    add(g, "write_stats(reps=10**9) (library)", stats_reps)
    add(g, "train-selector --timesteps 10**12", lambda f: _train_config(timesteps=10**12))
    add(
        g,
        "train-selector --hyperparams '{\"n_steps\": 10**12}'",
        lambda f: _train_config(hyperparams={"n_steps": 10**12}),
    )

    # 4. FIFOs where a file is read: refused from lstat, never opened (no hang)
    g = "FIFOs where a file is read (no hang)"

    def fifo_log(f):
        logs = os.path.join(f, "logs")
        os.makedirs(logs)
        os.mkfifo(os.path.join(logs, "seed_000.npz"))
        with _hang_limit():
            return _cli(["stats", logs, "--out", f"{f}/s"])

    def fifo_monitor(f):
        from ado_gym.training.train_selector import monitor_episodes

        os.makedirs(os.path.join(f, "monitor"))
        os.mkfifo(os.path.join(f, "monitor", "0.monitor.csv"))
        with _hang_limit():
            return monitor_episodes(f)

    def fifo_prior(f):
        from ado_gym.orchestration.competence import CompetenceMap

        path = os.path.join(f, "prior.npz")
        os.mkfifo(path)
        with _hang_limit():
            return CompetenceMap.load(path)

    def fifo_selector(f):
        path = os.path.join(f, "p.zip")
        os.mkfifo(path)
        with _hang_limit():
            return make_selector(f"ppo:{path}")

    add(g, "a log (stats LOGS)", fifo_log)
    add(g, "a monitor file (learning-curve RUN)", fifo_monitor)
    add(g, "a competence prior", fifo_prior)
    add(g, "a selector file (ppo:FIFO)", fifo_selector)

    # 5. outputs that are not files: refused before the work, never replaced
    g = "Outputs that are devices, FIFOs or files"

    def device_write(f):
        dev = _special_file(f, "out.bin")
        try:
            return atomic_write_bytes(dev, b"x")
        finally:
            _still_special(dev)

    def device_prior(f):
        dev = _special_file(f, "p.npz")
        try:
            return CompetenceMap(("M1", "M2", "M3"), 5).save(dev)
        finally:
            _still_special(dev)

    def device_stats(f):
        dev = _special_file(f, "s")
        try:
            return _cli(["stats", _logs(f), "--out", dev])
        finally:
            _still_special(dev)

    add(g, "atomic write onto a character device", device_write)
    add(g, "a competence map (fit-prior --out) saved onto a device", device_prior)
    add(g, "stats --out <a character device>", device_stats)

    def switches_out_file(f):
        out = _write(f, "taken", "mine")

        def no_logs(*a, **k):
            raise _WorkStarted()

        import ado_gym.eval.switches as sw

        real, sw.read_log = sw.read_log, no_logs
        try:
            return switch_points([_logs(f)], out=out)
        except _WorkStarted:
            raise RuntimeError("the logs were read before --out was refused") from None
        finally:
            sw.read_log = real

    add(g, "switch-points --out <a file> (checked before any log is read)", switches_out_file)

    # 6. one run per output folder
    g = "One run per output folder"

    def second_train(f):
        from ado_gym.training import train_selector as ts

        out = os.path.join(f, "run")
        cfg = ts.TrainConfig(env_id="ADOOffroadReplay-v0", timesteps=64, eval_freq=0)
        real, ts._vec_env = ts._vec_env, lambda *a, **k: (_ for _ in ()).throw(_WorkStarted())
        try:
            with FolderLock(out, "the first train-selector"):
                return ts.train_selector(cfg, out)
        except _WorkStarted:
            raise RuntimeError("the second run started training") from None
        finally:
            ts._vec_env = real

    def second_dataset(f):
        from ado_gym.eval.dataset import write_dataset

        out = os.path.join(f, "d")
        with FolderLock(out, "the first dataset"):
            return write_dataset([_logs(f)], out, "ado-gym/t/x-v0")

    add(g, "a second train-selector on one --out", second_train)
    add(g, "a second dataset on one --out", second_dataset)

    # 7. full disks: one line naming the disk, nothing half-written
    g = "Full disk (ENOSPC)"

    def collect_run(f, _):
        return _collect(f, 1.0, out=os.path.join(f, "out", "d.npz"))

    def dataset_run(f, logs):
        from ado_gym.eval.dataset import write_dataset

        return write_dataset([logs], os.path.join(f, "out"), "ado-gym/t/x-v0")

    def train_run(f, _):
        from ado_gym.training.train_selector import TrainConfig, train_selector

        cfg = TrainConfig(
            env_id="ADOOffroadReplay-v0",
            timesteps=64,
            n_envs=1,
            eval_freq=0,
            checkpoint_freq=0,
            progress_bar=False,
            hyperparams={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
        )
        return train_selector(cfg, os.path.join(f, "out"))

    def nothing(f):
        return None

    def a_log(f):
        return _logs(f)

    add(g, "collect", _full_disk(nothing, collect_run, 1000))
    add(g, "dataset", _full_disk(a_log, dataset_run, 1000))
    add(g, "train-selector", _full_disk(nothing, train_run, 1000))

    # 8. resource bombs in selector zips: sizes checked before anything is allocated
    g = "Resource bombs in selector zips"
    add(
        g,
        "description declaring a 40000 x 40000 network",
        lambda f: make_selector("ppo:" + _bomb_zip(os.path.join(f, "b.zip"), [40000, 40000])),
    )
    add(
        g,
        "description declaring 1000 layers",
        lambda f: make_selector("ppo:" + _bomb_zip(os.path.join(f, "b.zip"), [8] * 1000)),
    )
    add(
        g,
        "a 400 MB description entry",
        lambda f: make_selector(
            "ppo:" + _bomb_zip(os.path.join(f, "b.zip"), description_bytes=400 << 20)
        ),
    )
    return cases


def all_cases(fixtures: str, signals: bool = True) -> list[Case]:
    """Every case; ``fixtures`` must hold ``make_fixtures``' files."""
    return (
        crafted_cases(fixtures)
        + issue_cases(fixtures)
        + corruption_cases(fixtures)
        + cli_cases(fixtures)
        + (signal_cases() if signals else [])
    )


# -- the table ---------------------------------------------------------------------------------


def table(outcomes: list[Outcome]) -> str:
    groups: dict[str, list[Outcome]] = {}
    for o in outcomes:
        groups.setdefault(o.case.group, []).append(o)
    lines = [
        "| input class | cases tried | clear one-line errors | handled safely (no error "
        "needed) | tracebacks or bad input accepted | code executed from an untrusted file |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    total = {"n": 0, "clear": 0, "safe": 0, "traceback": 0, "ran": 0}
    for group, outs in groups.items():
        row = {
            "n": len(outs),
            "clear": sum(o.kind == "clear" for o in outs),
            "safe": sum(o.kind == "safe" for o in outs),
            "traceback": sum(o.kind == "traceback" for o in outs),
            "ran": sum(o.code_ran for o in outs),
        }
        for k in total:
            total[k] += row[k]
        planted = sum(o.case.marker is not None for o in outs)
        ran = f"{row['ran']} of {planted}" if planted else "-"
        lines.append(
            f"| {group} | {row['n']} | {row['clear']} | {row['safe']} | "
            f"{row['traceback']} | {ran} |"
        )
    planted = sum(o.case.marker is not None for o in outcomes)
    lines.append(
        f"| **all** | **{total['n']}** | **{total['clear']}** | **{total['safe']}** | "
        f"**{total['traceback']}** | **{total['ran']} of {planted}** |"
    )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help=f"put the table into {DOC}")
    p.add_argument("--list", action="store_true", help="print every case and its outcome")
    p.add_argument("--no-signals", action="store_true", help="skip the signal cases (~30 s)")
    p.add_argument("--only", default=None, help="run only the groups whose name holds this")
    args = p.parse_args(argv)
    if args.write and args.only:
        p.error("--write puts the whole table into the docs: run it without --only")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as scratch:
        fixtures = os.path.join(scratch, "fixtures")
        make_fixtures(fixtures)
        cases = all_cases(fixtures, signals=not args.no_signals)
        if args.only:
            cases = [c for c in cases if args.only.lower() in c.group.lower()]
        start = time.perf_counter()
        outcomes = [run_case(c, scratch) for c in cases]
        seconds = time.perf_counter() - start
    text = table(outcomes)
    print(text)
    print(f"\n{len(outcomes)} cases in {seconds:.0f} s")
    bad = [o for o in outcomes if o.kind == "traceback" or o.code_ran]
    for o in outcomes if args.list else bad:
        pending = f", fix pending in {o.case.pending}" if o.case.pending else ""
        print(
            f"- [{o.kind}{', CODE RAN' if o.code_ran else ''}{pending}] {o.case.group}: "
            f"{o.case.name}: {o.detail}"
        )
    if args.write:
        with open(DOC) as fh:
            doc = fh.read()
        block = f"{BEGIN}\n{text}\n{END}"
        doc = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: block, doc, flags=re.S)
        with open(DOC, "w") as fh:
            fh.write(doc)
        print(f"wrote the table into {DOC}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
