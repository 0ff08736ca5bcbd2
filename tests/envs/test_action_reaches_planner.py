"""The action reaches the planner: the model (and the joint action's budget) an env step is
asked for is the one MPPI plans with, seen from what the planner's choice does.

Each case drives one decision from the same seeded start on a test course. The executed
controls of model i in a library of four equal those of the same model at another index
in another library, and differ from the other models'; a model that believes the steering
is wired backwards steers the crawler the other way; a model that records its rollouts
sees the samples and horizon of the budget the action names.
"""

import contextlib

import numpy as np
import pytest

from tests.courses import CourseEnv, turned_start_course

P = "tests.plugins.my_plugins"
MIRRORED = f"{P}:MirroredBicycle"
RECORDING = f"{P}:RecordingBicycle"
#: The library under test: the three shipped models and a plug-in.
MODELS = ("M1", "M2", "M3", MIRRORED)
#: Privileged perception, no latency and no jitter: only the model and budget differ.
KW = dict(
    planner="lite",
    perception="privileged",
    decision_every=10,
    latency="zero",
    competence_prior=None,
    start_jitter=0.0,
)
SEED = 0


@contextlib.contextmanager
def env_of(models, **kwargs):
    env = CourseEnv(turned_start_course(), models=list(models), **KW, **kwargs)
    try:
        yield env
    finally:
        env.close()


def one_decision(env, action) -> dict:
    """The info of the first step from ``reset(seed=SEED)`` (a reset with the same seed
    repeats the episode, so one env serves every action)."""
    env.reset(seed=SEED)
    return env.step(action)[4]


@pytest.fixture(scope="module")
def library_controls():
    """{model spec: (10, 2) executed [throttle, steer] of its decision in ``MODELS``}."""
    with env_of(MODELS) as env:
        return {spec: one_decision(env, i)["cycle_controls"] for i, spec in enumerate(MODELS)}


@pytest.mark.parametrize("spec", MODELS)
def test_each_action_executes_its_own_models_plan(library_controls, spec):
    # the same model second in a two-model library (after a model not in MODELS): the
    # same seed and start give the same plan only if the index picks the model
    with env_of([f"{P}:ScaledBicycle", spec]) as env:
        alone = one_decision(env, 1)["cycle_controls"]
    np.testing.assert_array_equal(library_controls[spec], alone)


def test_different_models_execute_different_controls(library_controls):
    controls = list(library_controls.values())
    for i in range(len(controls)):
        for j in range(i + 1, len(controls)):
            assert np.abs(controls[i] - controls[j]).max() > 0.05, (MODELS[i], MODELS[j])


def test_a_model_that_believes_the_steering_reversed_steers_the_other_way(library_controls):
    # the crawler starts 0.6 rad left of the route: M1 steers right (negative) to come
    # back, the mirrored model (M1 with the steering negated) left
    assert library_controls["M1"][:, 1].mean() < -0.3
    assert library_controls[MIRRORED][:, 1].mean() > 0.3
    with env_of(["M1", MIRRORED]) as env:
        yaw_m1 = one_decision(env, 0)["cycle_states"][-1, 5]
        yaw_mirrored = one_decision(env, 1)["cycle_states"][-1, 5]
        start_yaw = env.course.start[2]
    assert yaw_m1 < start_yaw - 0.03 and yaw_mirrored > start_yaw + 0.03


#: Small budgets (K, H), of sizes no replay batch has.
BUDGETS = ((48, 10), (96, 20))


def planned_sizes(env, action) -> set[tuple[int, int]]:
    """The (K, H) batches the recording model (index 1) rolled out during one decision
    that are plans (K >= 48 samples; the counterfactual replays roll out a few windows)."""
    recorder = env.library[1]
    recorder.shapes.clear()
    one_decision(env, action)
    return {shape for shape in recorder.shapes if shape[0] >= BUDGETS[0][0]}


def test_the_joint_action_plans_at_the_budget_it_names():
    with env_of(["M1", RECORDING], budgets=[list(b) for b in BUDGETS]) as env:
        for b, budget in enumerate(BUDGETS):
            assert planned_sizes(env, np.array([1, b])) == {budget}
            assert planned_sizes(env, np.array([0, b])) == set()  # M1 planned
        # a bare model index plans at the reference budget (the last: the lite preset's
        # 256 x 20 is not a budget)
        assert env.reference_budget == 1
        assert planned_sizes(env, 1) == {BUDGETS[1]}
        small, large = (one_decision(env, np.array([1, b]))["cycle_controls"] for b in (0, 1))
    assert np.abs(small - large).max() > 0.05
