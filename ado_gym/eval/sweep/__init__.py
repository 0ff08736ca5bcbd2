"""Offline sweep of ADO's score weights (alpha, beta, gamma) over recorded episode logs.

The paper's Table III grid and Fig. 4a. A model's counterfactual error depends only on
what the robot executed, not on which model was driving, so one log says, for every
decision, what each model would have cost. Replaying the decision rule of
``ado_gym.orchestration.score`` over the log for every configuration therefore gives
the error and inference time each configuration would have reached, and the Pareto
front of those two. The log's observations are taken as they were recorded (the
offline assumption of the paper: switching does not change the competence estimates).

Modules: ``grid`` (the configurations), ``steps`` (the logs' decisions, checked and
pooled), ``choices`` (the rule's vectorised choices, exact at near ties), ``replay``
(each configuration's outcome, and the reference loop it must equal), ``front`` (Pareto
front, knee, operating point) and ``files`` (what ``ado-gym sweep`` writes, and the
command itself). The plot is
``eval.plots.plot_pareto``; ``policies.operating_point`` reads ``sweep.json`` back.
"""

from ado_gym.eval.sweep.choices import select_many
from ado_gym.eval.sweep.files import run_sweep, write_sweep
from ado_gym.eval.sweep.front import best_under, knee, operating_point, pareto_front
from ado_gym.eval.sweep.grid import MODES, TABLE3_GRID, Grid, as_configs
from ado_gym.eval.sweep.replay import Endpoint, SweepResult, sweep, sweep_loop
from ado_gym.eval.sweep.steps import choice_latency_ms

__all__ = [
    "MODES",
    "TABLE3_GRID",
    "Endpoint",
    "Grid",
    "SweepResult",
    "as_configs",
    "best_under",
    "choice_latency_ms",
    "knee",
    "operating_point",
    "pareto_front",
    "run_sweep",
    "select_many",
    "sweep",
    "sweep_loop",
    "write_sweep",
]
