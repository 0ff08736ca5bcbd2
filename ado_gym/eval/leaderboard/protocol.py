"""The leaderboard's protocol: which courses each phase drives, and the board's rows.

Every selector meets the same three phases (``eval.leaderboard.run``):

- **train** on training-split hazard courses only: fixed M1, M2 and M3 drive each
  training course once (the *recorded training episodes*, shared by every selector that
  learns from data: ADO's prior is fitted to them, the supervised selector learns from
  them); the bandits with carried state learn online, one episode per training course;
  PPO on the joint (model, MPPI budget) action learns online on the training courses in
  turn (``joint_timesteps`` env steps).
- **tune** on validation-split courses: a selector with a grid of hyperparameters runs
  each candidate there; the board keeps the best (most successes, then least inference).
  The supervised selector's threshold is tuned so, and the fixed arm's MPPI budget (one
  (model, budget) arm of the joint action in every decision, its model the one with most
  successes in the recorded training episodes).
- **test** on ``TEST_COURSES``, one episode per course per row, with the episode seed
  equal to the course seed.

A ``Protocol`` names the env and the course lists; ``PROTOCOLS`` holds ``standard`` (the
published board) and ``smoke`` (the same code on a few courses with the fast planner, for
tests and a first look). A ``Row`` is one line of the table: a label, a selector spec and
the env settings it runs with.
"""

from __future__ import annotations

import dataclasses

from ado_gym.config import check_number
from ado_gym.errors import ConfigError
from ado_gym.planning.config import DEFAULT_BUDGETS
from ado_gym.terrain.hazard_courses import TEST_SEEDS, TRAIN_SEEDS, VALIDATION_SEEDS

#: The frozen test list: the first 40 course seeds of the test split. Results are
#: reported on these and nothing is chosen by looking at them.
TEST_COURSES = tuple(TEST_SEEDS[:40])
#: Training and validation courses of the standard protocol: the first of each split.
#: (The shipped prior ``hazards-train`` was fitted on other training courses, the ones
#: episode seeds 0-7 draw from the split: 8506, 4731, 8375, 8115, 7264, 6707, 4450, 9449.)
TRAIN_COURSES = tuple(TRAIN_SEEDS[:8])
VALIDATION_COURSES = tuple(VALIDATION_SEEDS[:8])
#: The fixed models whose episodes on the training courses are the recorded training data.
RECORDED = ("fixed-m1", "fixed-m2", "fixed-m3")
#: The Minari id of the recorded training episodes' dataset (under ``OUT/train/dataset``).
DATASET_ID = "ado-gym/leaderboard/train-v0"
#: Online env steps of the standard board's ``ppo-joint`` row: about one CPU-hour of the
#: paper planner's joint env on this project's 2-core machine (docs/leaderboard.md).
JOINT_TIMESTEPS = 8_192
#: Bandits that learn online on the training courses with their state carried across
#: episodes (``policies.carried``), then play the test courses with what they learned.
CARRIED = ("ucb1", "thompson", "linucb", "linucb-ahead")


@dataclasses.dataclass(frozen=True)
class Protocol:
    """Where each phase drives.

    Attributes:
        name: the protocol's name. env_id: the env every phase uses (a hazards-course id).
        env_kwargs: settings on top of the id's, for every phase (e.g. a faster planner).
        train, validation, test: course seeds of each split.
        carried: bandits trained online with carried state. thresholds: the supervised
            selector's candidate thresholds, tuned on validation.
        eta: ADO's learning rate with the board's prior (the shipped prior's).
        replay_timesteps: log-replay env steps PPO and DQN train for.
        curve_sizes: recorded training episodes the learning curves fit to
            (``eval.leaderboard.curves``).
        carried_curve_sizes: online training episodes after which the carried bandits'
            learning curves take their state (at most the training courses).
        replay_curve_steps: log-replay env steps at which the PPO and DQN learning
            curves take a checkpoint (their curve run trains to the largest).
        joint_timesteps: online env steps (decisions) the ``ppo-joint`` row trains for on
            the training courses, with the joint (model, MPPI budget) action (>= 64).
        joint_curve_steps: online env steps at which the ``ppo-joint`` training keeps a
            checkpoint, the points of its learning curve (at most ``joint_timesteps``).
        arm_budgets: indices into the joint action's budgets (``DEFAULT_BUDGETS``) that
            the fixed arm's tuning tries on validation; None: every budget.
        branch_every, branch_seconds: the counterfactual branches of the learning curves'
            branch route (``curves.board_branches``): a decision point every
            ``branch_every`` decisions of each recorded training episode, where every
            model drives ``branch_seconds`` of simulated time.
    """

    name: str
    env_id: str
    env_kwargs: dict
    train: tuple
    validation: tuple
    test: tuple
    carried: tuple = CARRIED
    thresholds: tuple = (0.1, 0.2, 0.4)
    eta: float = 0.002
    replay_timesteps: int = 50_000
    curve_sizes: tuple = (1, 3, 8, 24)
    carried_curve_sizes: tuple = (1, 3, 8)
    replay_curve_steps: tuple = (5_000, 20_000, 50_000)
    joint_timesteps: int = JOINT_TIMESTEPS
    joint_curve_steps: tuple = (2_048, 4_096, JOINT_TIMESTEPS)
    arm_budgets: tuple | None = None
    branch_every: int = 20
    branch_seconds: float = 2.0

    def __post_init__(self) -> None:
        for split, seeds, valid in (
            ("train", self.train, TRAIN_SEEDS),
            ("validation", self.validation, VALIDATION_SEEDS),
            ("test", self.test, TEST_SEEDS),
        ):
            if not seeds or any(s not in valid for s in seeds):
                raise ConfigError(
                    f"protocol {self.name!r}: its {split} courses must be seeds of the "
                    f"{split} split ({valid.start}..{valid.stop - 1})"
                )
        for key in (
            "curve_sizes",
            "carried_curve_sizes",
            "replay_curve_steps",
            "joint_curve_steps",
        ):
            sizes = getattr(self, key)
            if not sizes or any(
                isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in sizes
            ):
                raise ConfigError(
                    f"protocol {self.name!r}: {key} must be positive integers, got {sizes!r}"
                )
        if self.arm_budgets is not None and (
            not self.arm_budgets
            or len(set(self.arm_budgets)) != len(self.arm_budgets)
            or any(
                isinstance(b, bool) or not isinstance(b, int) or not 0 <= b < len(DEFAULT_BUDGETS)
                for b in self.arm_budgets
            )
        ):
            raise ConfigError(
                f"protocol {self.name!r}: arm_budgets must be distinct indices 0..."
                f"{len(DEFAULT_BUDGETS) - 1} of the joint action's budgets, got "
                f"{self.arm_budgets!r}"
            )
        try:
            self.branch_settings()
        except ConfigError as err:  # BranchSettings names its own fields
            raise ConfigError(
                f"protocol {self.name!r}: branch_every={self.branch_every!r}, "
                f"branch_seconds={self.branch_seconds!r}: {err}"
            ) from None
        # at least one PPO minibatch (64 steps)
        check_number(
            f"protocol {self.name!r}: joint_timesteps",
            self.joint_timesteps,
            64,
            10**9,
            integer=True,
        )

    def branch_settings(self):
        """The ``eval.branches.BranchSettings`` of the branch route (checked there)."""
        from ado_gym.eval.branches import BranchSettings

        return BranchSettings(branch_seconds=self.branch_seconds, every=self.branch_every)

    def course_kwargs(self, split: str, seed: int) -> dict:
        """The env kwargs that drive course ``seed`` of ``split`` at every reset."""
        return {**self.env_kwargs, "course_split": split, "course_seed": int(seed)}


PROTOCOLS = {
    "standard": Protocol(
        "standard",
        "ADOOffroadProcedural-v0",
        {},
        TRAIN_COURSES,
        VALIDATION_COURSES,
        TEST_COURSES,
    ),
    # The same code on one course per phase with the lite planner and privileged
    # perception, 20 s at most per episode: it checks a set-up in minutes, and its
    # numbers say nothing about the selectors (the lite planner strands every model).
    "smoke": Protocol(
        "smoke",
        "ADOOffroadProcedural-v0",
        {"planner": "lite", "perception": "privileged", "max_seconds": 20.0},
        TRAIN_SEEDS[:1],
        VALIDATION_SEEDS[:1],
        TEST_COURSES[:1],
        carried=("ucb1",),
        thresholds=(0.2, 0.4),
        replay_timesteps=2_000,
        curve_sizes=(1, 3),
        carried_curve_sizes=(1,),
        replay_curve_steps=(500, 1_000),
        joint_timesteps=256,
        joint_curve_steps=(128, 256),
        arm_budgets=(0, 4),
    ),
}


def get_protocol(name: str) -> Protocol:
    if name not in PROTOCOLS:
        raise ConfigError(f"unknown protocol {name!r}; valid: {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name]


@dataclasses.dataclass(frozen=True)
class Row:
    """One line of the board.

    Attributes:
        label: the row's name in the table (its log folder). spec: selector spec.
        env_kwargs: settings on top of the protocol's for this row (ADO zero-shot runs
            with ``competence_prior=None``; every other row sees the board's prior).
        training: what the row learned from: ``none``, ``recorded`` (the shared recorded
            training episodes; ``supervised`` and ``fixed-arm`` are also tuned on the
            validation courses), ``replay`` (the log-replay env of those episodes) or
            ``online`` (its own training episodes: a carried bandit's, or ``ppo-joint``'s
            env steps) or ``shipped`` (the package's shipped prior, fitted outside the
            board).
    """

    label: str
    spec: str
    env_kwargs: dict = dataclasses.field(default_factory=dict)
    training: str = "none"
