"""Redraw the figures of the README and the docs from the commands' outputs.

Run from the repository root: ``python docs/figures/make_figures.py [--run DIR]
[--sweep DIR] [--plugins-sweep DIR]``.

- ``bars.png``: ``eval.plots.bar_chart`` of ``results/main/compare.json``;
- ``switches.png``: copied from ``results/switches/switches.png`` (``ado-gym
  switch-points``);
- ``performance_profile.png``: copied from ``results/main/performance_profile.png``
  (``ado-gym stats``);
- ``trajectories.jpg`` and ``pareto.png``: copied from ``--run DIR`` (the compare
  folder of Table I) and ``--sweep DIR`` (``ado-gym sweep`` of its logs) when given;
- ``plugins_pareto.png``: copied from ``--plugins-sweep DIR``, the ``ado-gym sweep``
  folder of docs/plugins.md's worked example.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil

from ado_gym.eval.plots import bar_chart

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", default=None, help="compare folder of Table I")
    parser.add_argument("--sweep", default=None, help="`ado-gym sweep` folder of its logs")
    parser.add_argument("--plugins-sweep", default=None, help="sweep of the plug-in example")
    args = parser.parse_args()
    copies = (
        ("--run", args.run, "trajectories.jpg", "trajectories.jpg"),
        ("--sweep", args.sweep, "pareto.png", "pareto.png"),
        ("--plugins-sweep", args.plugins_sweep, "pareto.png", "plugins_pareto.png"),
    )
    for flag, folder, name, _ in copies:
        if folder and not os.path.isfile(os.path.join(folder, name)):
            parser.error(f"{flag} {folder} has no {name}: name the output folder of that command")
    with open("results/main/compare.json") as fh:
        bar_chart(json.load(fh)["rows"], os.path.join(HERE, "bars.png"))
    shutil.copyfile("results/switches/switches.png", os.path.join(HERE, "switches.png"))
    shutil.copyfile(
        "results/main/performance_profile.png", os.path.join(HERE, "performance_profile.png")
    )
    for _, folder, name, target in copies:
        if folder:
            shutil.copyfile(os.path.join(folder, name), os.path.join(HERE, target))
    print(f"wrote the figures in {HERE}")


if __name__ == "__main__":
    main()
