"""The fuzz run: seeded malformed files (``benchmarks/malformed.py``) into every file reader
and every command that reads a file, each case in its own process.

    python benchmarks/fuzz.py --cases 20 --seed 0      # every target, 20 cases each
    python benchmarks/fuzz.py --only stats --cases 5   # targets whose name holds "stats"

A case writes one malformed file where a target expects its input, forks a child (the
package is imported once, in the parent) that calls the reader, or runs ``ado-gym ARGV``
through ``bad_inputs.run_cli``, and classifies what happened. A case passes when:

- the reader returned or raised a one-line ``AdoGymError``; the command exited with
  status 0, or with 2 and one line on stderr (``ok`` / ``clear``); anything else
  (another exception, a traceback on stderr, another status, a crash) is a ``traceback``;
- the child did not hang: it is ended and counted a ``hang`` once it has been blocked
  (sleeping with no CPU used) for ``HANG_S`` seconds in all, or has used ``HANG_S``
  seconds of CPU. CPU and blocked time, not wall time, so a busy machine does not make a
  slow case a hang; ``HARD_S`` of wall time ends any case;
- no pickle ran: a sample's payload creates ``marker`` when unpickled; it must not exist;
- nothing of a previous output was lost: a command's ``--out`` already holds a file of a
  previous run, which must be there, byte for byte, after the case; a case that failed
  must leave the folder as it found it.

``tests/reliability/test_fuzz_files.py`` runs it as a slow test (``-m slow``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bad_inputs  # noqa: E402
import malformed  # noqa: E402
from malformed import Sample  # noqa: E402

#: Seconds of CPU, or of being blocked, after which a case counts as a hang (the issue's limit).
HANG_S = 20.0
#: Wall seconds after which any case is ended (counted as a hang): a backstop on a busy machine.
HARD_S = 600.0
#: Seconds between two looks at a running child.
POLL_S = 0.05
#: The file a previous run left in a command's --out.
PREVIOUS = "previous_run.md"


@dataclasses.dataclass(frozen=True)
class Target:
    """One reader or command and the malformed inputs it gets.

    Attributes:
        name: ``reader: ...`` or ``command: ...``.
        samples: ``samples(fixtures, n, seed, marker)`` -> ``n`` ``Sample``s.
        place: ``place(folder, sample, fixtures)`` writes the sample (and any valid files
            around it) under ``folder``; returns the input path.
        call: for a reader ``call(path)`` (its return value is ignored); for a command
            ``call(path, out)`` -> the argv of ``ado-gym``.
        command: whether ``call`` gives an argv.
    """

    name: str
    samples: Callable[[str, int, int, str], list[Sample]]
    place: Callable[[str, Sample, str], str]
    call: Callable
    command: bool = False


@dataclasses.dataclass
class Result:
    target: str
    index: int
    how: str
    kind: str  # "ok", "clear", "traceback", "hang", "payload ran", "output lost"
    detail: str


# -- the valid bases ---------------------------------------------------------------------------


def _arrays(path: str) -> dict:
    with np.load(path, allow_pickle=False) as d:
        return {k: d[k] for k in d.files}


#: The metrics of the fuzz run's log: every one the summary tables and statistics average.
LOG_METRICS = {
    "success": True,
    "return": 1.0,
    "outcome": "success",
    "traversal_s": 3.0,
    "error_mean": 0.1,
    "error_var": 0.01,
    "inference_ms": 2.7,
}
LOG = "fuzz_log.npz"


def _log_arrays(fixtures: str) -> dict:
    return _arrays(os.path.join(fixtures, LOG))


def _log_meta(fixtures: str) -> dict:
    return json.loads(str(_log_arrays(fixtures)["meta"]))


def _log_samples(fixtures, n, seed, marker) -> list[Sample]:
    """Half damaged arrays, half a damaged ``meta`` member (its JSON text)."""
    arrays = _log_arrays(fixtures)
    out = malformed.npz_samples(arrays, n - n // 2, seed, marker)
    for s in malformed.json_samples(_log_meta(fixtures), n // 2, seed + 1):
        try:
            text = s.data.decode()
        except UnicodeDecodeError:
            text = s.data.decode("latin-1")  # a str member cannot hold raw bytes
        data = malformed.npz_bytes({**arrays, "meta": np.asarray(text)})
        out.append(Sample("npz", f"meta: {s.how}", data))
    return out


def _monitor_text() -> str:
    rows = [f"{r:.1f},{10 + i},{0.5 * i:.2f}" for i, r in enumerate(np.linspace(-3, 5, 12))]
    head = '#{"t_start": 1700000000.0, "env_id": "ADOReplay-v0"}'
    return "\n".join([head, "r,l,t", *rows]) + "\n"


SEEDS_DOC = {
    "algo": "ppo",
    "selected_seed": 0,
    "rule": "best validation return",
    "seeds": {
        "0": {"timesteps": [0, 100, 200], "validation_return": [0.1, 0.5, 0.9]},
        "1": {"timesteps": [0, 100, 200], "validation_return": [0.2, 0.4, 0.6]},
    },
}


def _minari(fixtures: str) -> str:
    return os.path.join(fixtures, "dataset")


def make_fixtures(fixtures: str) -> None:
    """``bad_inputs``' fixtures and a copy of the shipped Minari dataset."""
    bad_inputs.make_fixtures(fixtures)
    bad_inputs.small_log(os.path.join(fixtures, LOG), meta={"metrics": LOG_METRICS})
    bad_inputs._copy_dataset(fixtures)
    logs = os.path.join(fixtures, "logs")
    os.makedirs(logs)
    shutil.copy(os.path.join(fixtures, LOG), os.path.join(logs, "seed_000.npz"))
    rc, err = bad_inputs.run_cli(["sweep", logs, "--out", os.path.join(fixtures, "sweep")])
    if rc != 0:
        raise RuntimeError(f"the sweep of the valid log failed: {err[-300:]}")


def _sweep_doc(fixtures: str) -> dict:
    """The ``sweep.json`` of the valid log (``make_fixtures``)."""
    return _json_file(os.path.join(fixtures, "sweep", "sweep.json"))


def _place(name: str):
    """Place a sample as ``folder/name``."""

    def place(folder, sample, fixtures):
        return malformed.write(sample, folder, name)

    return place


def _place_minari(folder, sample, fixtures) -> str:
    dest = os.path.join(folder, "dataset")
    shutil.copytree(_minari(fixtures), dest)
    name = "main_data.hdf5" if sample.kind == "hdf5" else "metadata.json"
    malformed.write(sample, os.path.join(dest, "data"), name)
    return dest


def _minari_samples(fixtures, n, seed, marker) -> list[Sample]:
    data = os.path.join(_minari(fixtures), "data")
    with open(os.path.join(data, "metadata.json")) as fh:
        meta = json.load(fh)
    return malformed.hdf5_samples(os.path.join(data, "main_data.hdf5"), n - n // 2, seed) + (
        malformed.json_samples(meta, n // 2, seed + 1)
    )


def _zip_samples(fixtures, n, seed, marker) -> list[Sample]:
    from ado_gym.policies.policy_file import DESCRIPTION
    from ado_gym.policies.sb3 import SHIPPED

    with open(SHIPPED["ppo"], "rb") as fh:
        raw = fh.read()
    return malformed.zip_samples(raw, n, seed, marker, DESCRIPTION)


def _npz_of(path_of: Callable[[str], str]):
    def samples(fixtures, n, seed, marker):
        return malformed.npz_samples(_arrays(path_of(fixtures)), n, seed, marker)

    return samples


def _json_of(doc_of: Callable[[str], object]):
    def samples(fixtures, n, seed, marker):
        return malformed.json_samples(doc_of(fixtures), n, seed)

    return samples


def _json_file(path: str) -> object:
    with open(path) as fh:
        return json.load(fh)


# -- the readers -------------------------------------------------------------------------------


def _read_log(path):
    from ado_gym.eval.logs import read_log

    return read_log(path)


def _load_dataset(path):
    from ado_gym.training.dataset import load_dataset

    return load_dataset(path)


def _load_map(path):
    from ado_gym.orchestration.competence import CompetenceMap

    return CompetenceMap.load(path)


def _load_m2(path):
    from ado_gym.dynamics.m2_residual import BicycleResidual

    return BicycleResidual.load(path)


def _load_m3(path):
    from ado_gym.dynamics.m3_terrain_net import TerrainNet

    return TerrainNet.load(path)


def _load_gmm(path):
    from ado_gym.perception.classifier import TerrainGMM

    return TerrainGMM.load(path)


def _load_profile(path):
    from ado_gym.orchestration.latency import LatencyModel

    return LatencyModel(f"profile:{path}", ("M1", "M2", "M3"))


def _load_selector(path):
    from ado_gym.policies.sb3 import SB3Selector

    return SB3Selector("ppo", path)


def _load_replay(path):
    from ado_gym.envs.replay_data import load_replay_data

    return load_replay_data(path)


def _monitor(run):
    from ado_gym.training.train_selector import monitor_episodes

    return monitor_episodes(run)


def _seeds(run):
    from ado_gym.eval.curves import read_seeds

    return read_seeds(run)


def _operating_point(path):
    from ado_gym.policies.operating_point import load_operating_point

    return load_operating_point(path)


def _weights(name: str):
    def path_of(fixtures):
        from ado_gym.dynamics import weights

        return os.path.join(os.path.dirname(weights.__file__), "weights", name)

    return path_of


def _gmm_path(fixtures):
    from ado_gym.perception.classifier import DEFAULT_PARAMS_PATH

    return DEFAULT_PARAMS_PATH


def _profile_doc(fixtures):
    from ado_gym.orchestration.latency import DEFAULT_PROFILE

    return _json_file(DEFAULT_PROFILE)


def _fixture(name):
    return lambda fixtures: os.path.join(fixtures, name)


def _csv_samples(fixtures, n, seed, marker):
    return malformed.csv_samples(_monitor_text(), n, seed)


# -- the commands ------------------------------------------------------------------------------


def _log_folder(folder, sample, fixtures) -> str:
    """``folder/logs/`` holding one valid log and the malformed one."""
    logs = os.path.join(folder, "logs")
    os.makedirs(logs, exist_ok=True)
    shutil.copy(os.path.join(fixtures, LOG), os.path.join(logs, "seed_000.npz"))
    malformed.write(sample, logs, "seed_001.npz")
    return logs


def _run_folder(folder, sample, fixtures) -> str:
    """A ``train-selector`` run folder whose monitor file is the sample."""
    run = os.path.join(folder, "run")
    os.makedirs(os.path.join(run, "monitor"))
    malformed.write(sample, os.path.join(run, "monitor"), "0.monitor.csv")
    return run


def _weights_folder(folder, sample, fixtures) -> str:
    """A copy of the shipped weights folder whose M2 weights are the sample (and the valid
    dataset beside it, ``d.npz``)."""
    shutil.copy(os.path.join(fixtures, "data.npz"), os.path.join(folder, "d.npz"))
    weights = os.path.join(folder, "weights")
    shutil.copytree(os.path.dirname(_weights("m2_residual.npz")(fixtures)), weights)
    malformed.write(sample, weights, "m2_residual.npz")
    return weights


def _report_folder(folder, sample, fixtures) -> str:
    """A folder holding a sweep output whose ``sweep.json`` is the sample."""
    report = os.path.join(folder, "report")
    shutil.copytree(os.path.join(fixtures, "sweep"), os.path.join(report, "sweep"))
    malformed.write(sample, os.path.join(report, "sweep"), "sweep.json")
    return report


def _seeds_folder(folder, sample, fixtures) -> str:
    run = os.path.join(folder, "seeds")
    os.makedirs(run)
    malformed.write(sample, run, "seeds.json")
    return run


def targets() -> list[Target]:
    """Every reader of a file the package reads and every command that reads one."""
    readers = [
        ("episode log (eval.logs.read_log)", _log_samples, "log.npz", _read_log),
        (
            "dataset (training.dataset.load_dataset)",
            _npz_of(_fixture("data.npz")),
            "d.npz",
            _load_dataset,
        ),
        ("competence map (CompetenceMap.load)", _npz_of(_fixture("cm.npz")), "cm.npz", _load_map),
        (
            "M2 weights (BicycleResidual.load)",
            _npz_of(_weights("m2_residual.npz")),
            "m2_residual.npz",
            _load_m2,
        ),
        (
            "M3 weights (TerrainNet.load)",
            _npz_of(_weights("m3_terrain.npz")),
            "m3_terrain.npz",
            _load_m3,
        ),
        ("perception parameters (TerrainGMM.load)", _npz_of(_gmm_path), "gmm.npz", _load_gmm),
        (
            "latency profile (LatencyModel profile:)",
            _json_of(_profile_doc),
            "profile.json",
            _load_profile,
        ),
        ("selector zip (SB3Selector)", _zip_samples, "model.zip", _load_selector),
        (
            "operating point (sweep.json)",
            _json_of(_sweep_doc),
            "sweep.json",
            _operating_point,
        ),
    ]
    out = [
        Target(f"reader: {name}", samples, _place(file), call)
        for name, samples, file, call in readers
    ]
    out += [
        Target(
            "reader: Minari dataset (envs.replay_data.load_replay_data)",
            _minari_samples,
            _place_minari,
            _load_replay,
        ),
        Target(
            "reader: monitor CSV (train_selector.monitor_episodes)",
            _csv_samples,
            _run_folder,
            _monitor,
        ),
        Target(
            "reader: seeds.json (eval.curves.read_seeds)",
            _json_of(lambda f: SEEDS_DOC),
            _seeds_folder,
            _seeds,
        ),
    ]
    commands = [
        ("stats", lambda p, o: ["stats", p, "--out", o, "--reps", "20"]),
        ("switch-points", lambda p, o: ["switch-points", p, "--out", o]),
        ("sweep", lambda p, o: ["sweep", p, "--out", o, "--mode", "reactive"]),
        (
            "fit-prior",
            lambda p, o: ["fit-prior", p, "--prior", os.path.join(o, "prior.npz"), "--held-out"],
        ),
        ("dataset", lambda p, o: ["dataset", p, "--out", o, "--id", "ado-gym/fuzz/case-v0"]),
        ("ope", lambda p, o: ["ope", p, "--out", o]),
    ]
    out += [
        Target(f"command: {name} (a malformed log)", _log_samples, _log_folder, argv, True)
        for name, argv in commands
    ]
    out += [
        Target(
            "command: learning-curve (a malformed monitor CSV)",
            _csv_samples,
            _run_folder,
            lambda p, o: ["learning-curve", p, "--picture", os.path.join(o, "curve.png")],
            True,
        ),
        Target(
            "command: train-models (a malformed dataset)",
            _npz_of(_fixture("data.npz")),
            _place("data.npz"),
            # a folder of its own under OUT: train-models writes its weights as one set
            lambda p, o: (
                ["train-models", "--data", p, "--out", os.path.join(o, "w"), "--iters", "2"]
                + ["--m3-iters", "2", "--ae-iters", "2"]
            ),
            True,
        ),
        Target(
            "command: eval-models (malformed M2 weights)",
            _npz_of(_weights("m2_residual.npz")),
            _weights_folder,
            lambda p, o: (
                ["eval-models", "--data", os.path.join(os.path.dirname(o), "d.npz")]
                + ["--weights", p, "--json-file", os.path.join(o, "accuracy.json")]
            ),
            True,
        ),
        Target(
            "command: report (a malformed sweep.json)",
            _json_of(_sweep_doc),
            _report_folder,
            lambda p, o: ["report", p],
            True,
        ),
        Target(
            "command: learning-curve (a malformed seeds.json)",
            _json_of(lambda f: SEEDS_DOC),
            _seeds_folder,
            lambda p, o: ["learning-curve", p, "--picture", os.path.join(o, "curve.png")],
            True,
        ),
    ]
    return out


# -- running a case ----------------------------------------------------------------------------


def _child(target: Target, path: str, out: str) -> tuple[str, str]:
    """(kind, detail) of one call, in the child."""
    from ado_gym.errors import AdoGymError

    if target.command:
        rc, err = bad_inputs.run_cli(target.call(path, out))
        lines = [ln for ln in err.splitlines() if ln.strip()]
        # a skipped file is a one-line warning; an error is the last line
        errors = [ln for ln in lines if not ln.startswith("warning: ")]
        if "Traceback" in err or rc not in (0, 2) or (rc == 2 and len(errors) != 1):
            return "traceback", f"exit status {rc}, stderr {err[-400:]!r}"
        if rc == 0 and errors:
            return "traceback", f"exit status 0 with stderr {err[-400:]!r}"
        return ("ok" if rc == 0 else "clear"), (errors or lines or [""])[-1]
    try:
        target.call(path)
    except AdoGymError as exc:
        text = str(exc)
        if text and "\n" not in text:
            return "clear", text
        return "traceback", f"multi-line message: {text[:400]!r}"
    except Exception as exc:  # noqa: BLE001 - what we classify
        return "traceback", f"{type(exc).__name__}: {str(exc)[:400]}"
    return "ok", ""


def _proc_times(pid: int) -> tuple[str, float]:
    """(state letter, CPU seconds used) of a running process, from /proc."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return fields[0], (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_in_child(target: Target, path: str, out: str, hang_s: float = HANG_S) -> tuple[str, str]:
    """Fork, run the case in the child, wait for it within the hang limit."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller (pytest, the loop)
        os.close(read_fd)
        try:
            kind, detail = _child(target, path, out)
        except BaseException as exc:  # noqa: BLE001 - SystemExit, RecursionError, anything
            kind, detail = "traceback", f"{type(exc).__name__}: {str(exc)[:400]}"
        os.write(write_fd, json.dumps([kind, detail[:1000]]).encode())
        os._exit(0)
    os.close(write_fd)
    start, blocked, last_cpu, verdict = time.monotonic(), 0.0, 0.0, None
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        try:
            state, cpu = _proc_times(pid)
        except (OSError, IndexError):
            continue  # exited between the two looks
        if state in "SD" and cpu == last_cpu:
            blocked += POLL_S
        last_cpu = cpu
        if blocked >= hang_s or cpu >= hang_s or time.monotonic() - start >= HARD_S:
            verdict = f"hang: blocked {blocked:.1f} s, CPU {cpu:.1f} s"
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            break
        time.sleep(POLL_S)
    with os.fdopen(read_fd, "rb") as fh:
        report = fh.read()
    if verdict:
        return "hang", verdict
    if not report:
        return "traceback", f"the child died (wait status {status})"
    kind, detail = json.loads(report)
    return kind, detail


def _snapshot(folder: str) -> dict[str, bytes]:
    """{relative path: bytes} of the files under ``folder``; the lock file stays by design
    (an ``flock`` on it is the lock, removing it would race a second run)."""
    from ado_gym.io import LOCK_NAME

    files = {}
    for root, _, names in os.walk(folder):
        for name in names:
            if name == LOCK_NAME:
                continue
            path = os.path.join(root, name)
            with open(path, "rb") as fh:
                files[os.path.relpath(path, folder)] = fh.read()
    return files


def run_case(
    target: Target, index: int, sample: Sample, fixtures: str, scratch: str, hang_s: float = HANG_S
) -> Result:
    """One case: place the sample, run it in a child, check the marker and the output."""
    folder = tempfile.mkdtemp(dir=scratch)
    marker = os.path.join(scratch, "PAYLOAD_RAN")
    try:
        path = target.place(folder, sample, fixtures)
        out = os.path.join(folder, "out")
        os.makedirs(out)
        with open(os.path.join(out, PREVIOUS), "w") as fh:
            fh.write(f"the output of a previous run, case {index}\n")
        before = _snapshot(out)
        kind, detail = run_in_child(target, path, out, hang_s)
        after = _snapshot(out)
        if os.path.exists(marker):
            os.remove(marker)
            kind, detail = "payload ran", f"the marker appeared ({detail})"
        elif after.get(PREVIOUS) != before[PREVIOUS]:
            kind, detail = "output lost", f"{PREVIOUS} changed or removed ({detail})"
        elif kind in ("clear", "traceback") and after != before:
            changed = sorted(set(after) ^ set(before))
            kind, detail = "output lost", f"a failed run left {changed} ({detail})"
        return Result(target.name, index, sample.how, kind, detail)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def warm() -> None:
    """Import what the readers and commands need, once, before the children fork."""
    import importlib

    for name in (
        "ado_gym.cli",
        "ado_gym.eval.logs",
        "ado_gym.eval.stats",
        "ado_gym.eval.sweep",
        "ado_gym.eval.dataset",
        "ado_gym.eval.curves",
        "ado_gym.training.dataset",
        "ado_gym.training.train_selector",
        "ado_gym.orchestration.competence",
        "ado_gym.orchestration.latency",
        "ado_gym.dynamics.m2_residual",
        "ado_gym.dynamics.m3_terrain_net",
        "ado_gym.perception.classifier",
        "ado_gym.policies.sb3",
        "ado_gym.envs.replay_data",
        "h5py",
        "matplotlib.pyplot",
    ):
        importlib.import_module(name)


def fuzz(cases: int, seed: int, only: str = "", hang_s: float = HANG_S, log=None) -> list[Result]:
    """``cases`` seeded cases of every target (whose name holds ``only``)."""
    warm()
    results = []
    with tempfile.TemporaryDirectory(prefix="ado-gym-fuzz-") as scratch:
        fixtures = os.path.join(scratch, "fixtures")
        make_fixtures(fixtures)
        marker = os.path.join(scratch, "PAYLOAD_RAN")
        for t, target in enumerate(targets()):
            if only not in target.name:
                continue
            samples = target.samples(fixtures, cases, seed * 1000 + t, marker)
            for i, sample in enumerate(samples):
                r = run_case(target, i, sample, fixtures, scratch, hang_s)
                results.append(r)
                if log:
                    print(
                        f"{r.kind:12} {r.target} #{r.index} [{r.how[:70]}] {r.detail[:160]}",
                        file=log,
                        flush=True,
                    )
    return results


FAILURES = ("traceback", "hang", "payload ran", "output lost")


def summary(results: list[Result]) -> str:
    """A markdown table: per target, cases and outcomes."""
    kinds = ("ok", "clear", *FAILURES)
    rows = ["| target | cases | " + " | ".join(kinds) + " |", "|---|" + "---:|" * (len(kinds) + 1)]
    names = list(dict.fromkeys(r.target for r in results))
    for name in [*names, "all"]:
        mine = [r for r in results if name in ("all", r.target)]
        counts = [sum(r.kind == k for r in mine) for k in kinds]
        rows.append(f"| {name} | {len(mine)} | " + " | ".join(map(str, counts)) + " |")
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=20, help="cases per target")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", default="", help="only targets whose name holds this")
    args = p.parse_args(argv)
    results = fuzz(args.cases, args.seed, args.only, log=sys.stdout)
    print(summary(results))
    return 1 if any(r.kind in FAILURES for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
