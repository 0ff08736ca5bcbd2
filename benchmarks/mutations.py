"""Mutation check: each mutation of the benchmark's claims must fail a default-run test.

Run: ``python benchmarks/mutations.py [NAME ...]`` from the repository root (default:
every mutation). For each mutation it copies the tracked files of the checkout into a
temporary folder, applies one textual change to the package there, runs the tests that
guard the claim (in one process, ``-n 0``, against the copy: ``PYTHONPATH`` puts it
first) and prints whether they failed, as they must. Exit code 1 if any mutation
survived or no longer applies (its text is not in the source: update the mutation).

The mutations:

- ``mppi-fixed-model``: MPPI plans with the first model it was ever given, whatever model
  it is asked for;
- ``loop-first-model``: the closed loop plans with the library's first model whatever the
  action;
- ``ignore-budget``: the closed loop ignores the joint action's budget;
- ``swap-latencies``: M1's and M3's nominal latencies are swapped;
- ``drop-beta-vk``: the proactive score loses its ``beta * V_k`` term;
- ``never-stuck``: the env never reports ``stuck`` (a stranded crawler times out).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class Mutation:
    """Replace ``old`` by ``new`` in ``path`` (once); ``tests`` must then fail."""

    path: str
    old: str
    new: str
    tests: tuple[str, ...]


ACTION = "tests/envs/test_action_reaches_planner.py"
MUTATIONS = {
    "mppi-fixed-model": Mutation(
        "ado_gym/planning/mppi.py",
        "        states = model.rollout(",
        "        self._fixed = getattr(self, '_fixed', model)\n"
        "        states = self._fixed.rollout(",
        (ACTION,),
    ),
    "loop-first-model": Mutation(
        "ado_gym/planning/closed_loop.py",
        "            self.planner_library[model_index],\n            self.planner_terrain,",
        "            self.planner_library[0],\n            self.planner_terrain,",
        (ACTION,),
    ),
    "ignore-budget": Mutation(
        "ado_gym/planning/closed_loop.py",
        '            at_budget = {"budget": budget}\n',
        "            pass\n",
        (f"{ACTION}::test_the_joint_action_plans_at_the_budget_it_names",),
    ),
    "swap-latencies": Mutation(
        "ado_gym/orchestration/latency.py",
        "            return self.nominal_s[model_index]\n",
        "            return self.nominal_s[{0: 2, 2: 0}.get(model_index, model_index)]\n",
        ("tests/envs/test_env.py::test_info_and_render",),
    ),
    "drop-beta-vk": Mutation(
        "ado_gym/orchestration/score.py",
        "a[..., None] * E_k + b[..., None] * V_k",
        "a[..., None] * E_k + 0 * b[..., None] * V_k",
        ("tests/orchestration/test_scores_by_hand.py",),
    ),
    "never-stuck": Mutation(
        "ado_gym/envs/ado_offroad.py",
        '            return "stuck"\n',
        "            pass\n",
        ("tests/envs/test_consequences.py::test_m1_strands_in_the_bunker",),
    ),
}


def tracked_copy(dest: pathlib.Path) -> None:
    """The checkout's tracked files (as they are on disk) under ``dest``."""
    files = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.split(b"\0")
    for name in filter(None, files):
        source = ROOT / os.fsdecode(name)
        if source.is_file():
            target = dest / os.fsdecode(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def run(name: str, mutation: Mutation) -> str:
    """``killed`` (a test failed), ``SURVIVED`` or ``NOT APPLIED``."""
    with tempfile.TemporaryDirectory(prefix="ado-gym-mutant-") as tmp:
        copy = pathlib.Path(tmp)
        tracked_copy(copy)
        path = copy / mutation.path
        text = path.read_text()
        if text.count(mutation.old) != 1:
            return "NOT APPLIED"
        path.write_text(text.replace(mutation.old, mutation.new))
        env = {**os.environ, "PYTHONPATH": str(copy), "OMP_NUM_THREADS": "1"}
        cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-n", "0", "-p", "no:cacheprovider"]
        done = subprocess.run(
            [*cmd, *mutation.tests], cwd=copy, env=env, capture_output=True, text=True
        )
        if done.returncode not in (0, 1):
            sys.stderr.write(done.stdout[-2000:] + done.stderr[-2000:])
            return f"ERROR (pytest exit {done.returncode})"
        return "killed" if done.returncode == 1 else "SURVIVED"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"of {', '.join(MUTATIONS)} (default: all)")
    names = parser.parse_args().names or list(MUTATIONS)
    unknown = [n for n in names if n not in MUTATIONS]
    if unknown:
        parser.error(f"unknown mutation(s) {unknown}; valid: {', '.join(MUTATIONS)}")
    bad = 0
    for name in names:
        result = run(name, MUTATIONS[name])
        bad += result != "killed"
        print(f"{name:<18} {result}", flush=True)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
