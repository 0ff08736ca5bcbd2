"""Hashes of the models' rollouts, the path cost and MPPI plans: a check that a speed-up
changes no bit of any output.

Run it in two checkouts and compare the two outputs, e.g.::

    python benchmarks/hash_outputs.py > new.txt
    PYTHONPATH=/path/to/old/checkout python benchmarks/hash_outputs.py > old.txt
    diff old.txt new.txt && echo identical

(``PYTHONPATH`` takes the old package ahead of the installed one; run the script by
path, not with ``-c``, so the current directory is not searched first.) Each line is
one case: on the ``rocky`` course M1-M3 rollouts at K = 1-40, 64, 100, 256, 257, 1000
and 2000 samples x H = 1, 10, 20, 30 steps and the path cost of each at two progress
values (one with the goal in reach); on the testbed a few of those sizes; rollouts
with autograd enabled at K = 1, 5, 64, 300; and on both courses four planning calls
per model and preset at two throttle caps, then one sampling call after a reseed.
About 10 s on 2 cores.
"""

from __future__ import annotations

import hashlib

import torch

from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.planning.costs import PathCost
from ado_gym.planning.mppi import MPPI, MPPIConfig
from ado_gym.terrain.courses import make_course


def digest(t: torch.Tensor) -> str:
    """The first 10 hex digits of the SHA-256 of a tensor's bytes."""
    return hashlib.sha256(t.detach().contiguous().numpy().tobytes()).hexdigest()[:10]


def random_start(k: int, gen: torch.Generator) -> torch.Tensor:
    """(k, 12) start states around the map centre, moving, slightly tilted."""
    x0 = torch.zeros(k, 12)
    x0[:, :2] = torch.rand(k, 2, generator=gen) * 4 - 2
    x0[:, 3:6] = torch.rand(k, 3, generator=gen) - 0.5
    x0[:, 6] = torch.rand(k, generator=gen)
    x0[:, 7] = torch.rand(k, generator=gen) * 0.1
    x0[:, 11] = torch.rand(k, generator=gen) - 0.5
    return x0


def main() -> None:
    library = load_library()
    for name in ("rocky", "testbed"):
        course = make_course(name)
        terrain = TerrainMap.from_course(course)
        cost = PathCost.for_course(course, terrain)
        sizes = (
            [*range(1, 41), 64, 100, 256, 257, 1000, 2000] if name == "rocky" else [1, 7, 256, 2000]
        )
        with torch.inference_mode():
            for k in sizes:
                for h in (1, 10, 20, 30):
                    gen = torch.Generator().manual_seed(k * 100 + h)
                    x0 = random_start(k, gen)
                    u = torch.rand(k, h, 2, generator=gen) * 2 - 1
                    outs = [m.rollout(x0, u, terrain) for m in library]
                    far = [digest(cost(o, u, float(k % 7))) for o in outs]
                    in_reach = cost.length - 1.0 - (k % 5)  # the goal in reach
                    near = [digest(cost(o, u, in_reach)) for o in outs]
                    print(name, k, h, *[digest(o) for o in outs], *far, *near)
        for k in (1, 5, 64, 300):  # autograd enabled
            gen = torch.Generator().manual_seed(k)
            x0 = torch.zeros(k, 12)
            x0[:, :2] = torch.rand(k, 2, generator=gen) * 4 - 2
            x0[:, 6] = torch.rand(k, generator=gen)
            u = torch.rand(k, 10, 2, generator=gen) * 2 - 1
            outs = [m.rollout(x0, u, terrain) for m in library]
            print("grad", name, k, *[digest(o) for o in outs])
        near_goal = cost.at(cost.length - 1.0)  # plans with the goal within the corridor
        for preset in ("paper", "fast"):
            for model in library:
                for cap in (1.0, 0.5):
                    planner = MPPI(getattr(MPPIConfig, preset)())
                    state = torch.zeros(12)
                    state[:2] = torch.tensor(course.waypoints[0])
                    parts = []
                    for _ in range(4):
                        plan = planner.plan(state, model, terrain, near_goal, throttle_max=cap)
                        parts += [
                            plan.u0,
                            plan.trajectory.flatten(),
                            plan.nominal.flatten(),
                            torch.tensor([plan.best_cost]),
                        ]
                        state = plan.trajectory[1].clone()
                    planner.reset(3)
                    parts.append(planner.sample_controls(cap).flatten())
                    print(name, preset, model.name, cap, digest(torch.cat(parts)))


if __name__ == "__main__":
    main()
