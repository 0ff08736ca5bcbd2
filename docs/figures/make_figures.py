"""Redraw the figures of the README and the docs from the commands' outputs.

Run from the repository root: ``python docs/figures/make_figures.py [--sweep DIR]``.

- ``testbed_bars.png``: ``eval.plots.bar_chart`` of ``results/testbed/compare.json`` (the
  rows ``ado-gym compare`` wrote; see docs/results.md for the commands);
- ``ppo_fast_learning_curve.png``: ``ado-gym learning-curve results/ppo_fast``;
- ``testbed_pareto.png``: copied from ``DIR/pareto.png`` when ``--sweep DIR`` names the
  output folder of ``ado-gym sweep`` on the testbed logs (the sweep needs the logs, which
  the repository does not ship);
- ``v1_bars.png``: ``eval.plots.bar_chart`` of ``results/v1/main/compare.json``;
- ``v1_switches.png``: copied from ``results/v1/switches/switches.png`` (``ado-gym
  switch-points``);
- ``v1_performance_profile.png``: copied from ``results/v1/main/performance_profile.png``
  (``ado-gym stats``);
- ``v1_trajectories.jpg`` and ``v1_pareto.png``: copied from ``--v1-run DIR`` (the compare
  folder of the v1 Table I) and ``--v1-sweep DIR`` when given;
- ``plugins_v1_pareto.png``: copied from ``--plugins-sweep DIR``, the ``ado-gym sweep``
  folder of docs/plugins.md's worked example.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil

from ado_gym.eval.plots import bar_chart
from ado_gym.training.train_selector import plot_learning_curve

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sweep", default=None, help="output folder of `ado-gym sweep`")
    parser.add_argument("--v1-run", default=None, help="compare folder of the v1 Table I")
    parser.add_argument("--v1-sweep", default=None, help="`ado-gym sweep` folder of its logs")
    parser.add_argument("--plugins-sweep", default=None, help="sweep of the plug-in example")
    args = parser.parse_args()
    for flag, folder, name in (
        ("--sweep", args.sweep, "pareto.png"),
        ("--v1-run", args.v1_run, "trajectories.jpg"),
        ("--v1-sweep", args.v1_sweep, "pareto.png"),
        ("--plugins-sweep", args.plugins_sweep, "pareto.png"),
    ):
        if folder and not os.path.isfile(os.path.join(folder, name)):
            parser.error(f"{flag} {folder} has no {name}: name the output folder of that command")
    with open("results/testbed/compare.json") as fh:
        rows = json.load(fh)["rows"]
    bar_chart(rows, os.path.join(HERE, "testbed_bars.png"))
    plot_learning_curve("results/ppo_fast", os.path.join(HERE, "ppo_fast_learning_curve.png"))
    if args.sweep:
        shutil.copyfile(
            os.path.join(args.sweep, "pareto.png"), os.path.join(HERE, "testbed_pareto.png")
        )
    with open("results/v1/main/compare.json") as fh:
        bar_chart(json.load(fh)["rows"], os.path.join(HERE, "v1_bars.png"))
    shutil.copyfile("results/v1/switches/switches.png", os.path.join(HERE, "v1_switches.png"))
    shutil.copyfile(
        "results/v1/main/performance_profile.png", os.path.join(HERE, "v1_performance_profile.png")
    )
    for folder, name, target in (
        (args.v1_run, "trajectories.jpg", "v1_trajectories.jpg"),
        (args.v1_sweep, "pareto.png", "v1_pareto.png"),
        (args.plugins_sweep, "pareto.png", "plugins_v1_pareto.png"),
    ):
        if folder:
            shutil.copyfile(os.path.join(folder, name), os.path.join(HERE, target))
    print(f"wrote the figures in {HERE}")


if __name__ == "__main__":
    main()
