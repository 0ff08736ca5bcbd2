"""A CI-sized guard of the headline: on a short course with the proving ground's structure
(a concrete apron, then a sand bunker whose centre lies 0.7 radii off the route, as the
proving ground's lie 0.6-0.85 radii off it; ``tests/courses.py``), fixed M1 strands and
fixed M3 gets through. Proactive ADO from the shipped prior starts on M3, takes M1 over
the apron and, in the bowl, alternates between M3 and M1 decision by decision and
strands: recorded as it is (on the proving ground it gets through, docs/results.md).

The env is ``ADOOffroadFast-v0``'s (privileged perception, a decision every 10 cycles,
jetson latency, 5 cm start jitter) with the lite planner (K = 256, H = 20: a CI-sized
episode; on this short course M3 still foresees the bowl with it) and
``ado_gym.SHIPPED_ADO`` (the ``hazards-train`` prior at eta 0.002), seed 0, with the
default (fused) rollouts. ``EXPECTED``
pins each selector's outcome, success, decisions per model (M1, M2, M3) and simulated
traversal time; a change of dynamics, planner, selector or reward that changes one of
them fails here, and the
values are then remade, after checking the change is meant, with

    PYTHONPATH=. OMP_NUM_THREADS=1 python -m tests.eval.test_headline

which prints ``EXPECTED`` as it must be written below. The full fingerprint of the
published results stays a benchmark (``benchmarks/hash_outputs.py``).
"""

from __future__ import annotations

import pprint

import numpy as np
import pytest

import ado_gym
from ado_gym.eval.runner import run_episode
from ado_gym.policies.base import make_selector
from tests.courses import CourseEnv, bunker_course

KW = dict(
    ado_gym.ENV_SPECS["ADOOffroadFast-v0"],
    **ado_gym.SHIPPED_ADO,
    planner="lite",
    stuck_seconds=3.0,
    max_seconds=20.0,
)
SEED = 0

EXPECTED = {
    "fixed-m1": {
        "outcome": "stuck",
        "success": False,
        "decisions": (30, 0, 0),
        "traversal_s": 5.96,
    },
    "fixed-m3": {
        "outcome": "success",
        "success": True,
        "decisions": (0, 0, 30),
        "traversal_s": 5.98,
    },
    "ado-proactive": {
        "outcome": "stuck",
        "success": False,
        "decisions": (16, 0, 18),
        "traversal_s": 6.68,
    },
}
#: The bunker's centre off the route, as a share of its radius.
OFFSET = 0.7


def headline(selector: str) -> dict:
    """What ``EXPECTED`` pins for one selector's episode."""
    env = CourseEnv(bunker_course(offset=OFFSET), **KW)
    try:
        record = run_episode(env, make_selector(selector), seed=SEED)
    finally:
        env.close()
    return {
        "outcome": record.metrics["outcome"],
        "success": bool(record.metrics["success"]),
        "decisions": tuple(int(c) for c in np.bincount(record.actions, minlength=3)),
        "traversal_s": round(float(record.metrics["traversal_s"]), 2),
    }


@pytest.mark.parametrize("selector", ["fixed-m1", "fixed-m3", "ado-proactive"])
def test_the_headline_on_the_short_course(selector):
    assert headline(selector) == EXPECTED[selector]


if __name__ == "__main__":
    from ado_gym.workers import one_thread

    one_thread()
    pprint.pprint({s: headline(s) for s in ("fixed-m1", "fixed-m3", "ado-proactive")})
