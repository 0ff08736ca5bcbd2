"""Snapshots of a running ``ADOOffroadEnv`` and restoring them (``env.snapshot()``,
``env.restore(snap)``).

A snapshot holds two things:

- the **whole state** at a decision boundary, composed from each piece's own
  ``get_state``: the world (Bullet's ``saveState`` of the world's client, the vehicle's
  command, wheel speeds and rut offsets, the soil's per-wheel sinkage, the clocks), the
  planner's warm start and noise generator, the tracked progress, perception's semantic
  map, the history ring buffer, the competence map, P(k | xi_future), the env's episode
  bookkeeping (progress and stuck tracking, the driven path, metrics so far) and
  ``np_random``;
- the **recipe** of the episode so far: ``np_random``'s state at the reset, the reset
  options and every action since.

``restore(snap)`` (exact, the default) re-simulates the recipe from a fresh reset and
checks that it lands on the snapshot, bit for bit: the only exact restore, because Bullet's
``restoreState`` brings back poses and velocities but not its solver's contact warm start,
so a restored world continues differently from the one that was saved (measured on the
proving ground: about 4 mm/s after one 240 Hz substep, centimetres within half a second;
a ``.bullet`` file restores exactly what ``restoreState`` does). It costs the episode's
wall time so far. ``restore(snap, exact=False)`` uses ``restoreState`` and every
piece's ``set_state``: a few milliseconds, and deterministic (restoring a snapshot twice
gives the same continuation twice), but not the continuation of the saved world; an env
restored that way cannot be restored exactly or deep-copied from there on.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from ado_gym.errors import AdoGymError
from ado_gym.orchestration.latency import latency_mode

#: The env's episode bookkeeping, restored with a fast restore (deep copies).
BOOKKEEPING = (
    "_active",
    "_budget",
    "_throttle_max",
    "_latest_errors",
    "_path_xy",
    "_path_models",
    "_plan_xy",
    "_episode",
    "_last_progress",
    "_best_progress",
    "_best_progress_t",
)


@dataclasses.dataclass
class EnvSnapshot:
    """One env's state at a decision boundary (in memory; see the module docstring).

    Attributes:
        owner: ``id`` of the env that took it. episode: that env's reset count then.
        time_s: simulated time, s. decisions: env steps since the reset.
        loop: ``OrchestratedLoop.get_state`` (Bullet state included).
        bookkeeping: the env's episode bookkeeping (``BOOKKEEPING``).
        rng: ``np_random``'s bit-generator state.
        reset_rng: ``np_random``'s state at the reset. options: the reset options.
        prior: the ``CompetenceMap`` the episode started from (None: empty).
        actions: (model, budget) of every step since the reset.
        exact: whether the recipe reproduces this state (False after a fast restore).
        vehicle: (12,) vehicle state, the check of an exact restore.
    """

    owner: int
    episode: int
    time_s: float
    decisions: int
    loop: dict
    bookkeeping: dict
    rng: dict
    reset_rng: dict
    options: dict
    prior: object
    actions: tuple
    exact: bool
    vehicle: np.ndarray


class Snapshots:
    """``ADOOffroadEnv``'s snapshot, restore and copy methods (the env mixes them in)."""

    def snapshot(self) -> EnvSnapshot:
        """The whole state now, in memory (between steps, after ``reset``)."""
        self._check_open()
        if self._loop is None:
            raise AdoGymError("call reset() before snapshot()")
        return take(self)

    def restore(self, snap: EnvSnapshot, exact: bool = True) -> None:
        """Back to ``snap``: exactly by re-simulation (default), or fast with Bullet's
        ``restoreState`` (``exact=False``: deterministic, not bit-identical)."""
        self._check_open()
        restore(self, snap, exact)

    def release(self, snap: EnvSnapshot) -> None:
        """Free ``snap``'s copy of the Bullet state (it can still be restored exactly)."""
        release(self, snap)

    def __deepcopy__(self, memo) -> Snapshots:
        """A new env with its own simulation, re-simulated to this env's state."""
        self._check_open()
        if not self._exact_line:
            raise AdoGymError(
                "this env was restored with exact=False, which cannot be re-simulated: "
                "deep-copy it before such a restore, or make a new env"
            )
        other = type(self)(render_mode=self.render_mode, **copy.deepcopy(self._kwargs))
        memo[id(self)] = other
        other.spec = self.spec  # gym.make's record of the id and kwargs
        if self._loop is not None:
            other.np_random.bit_generator.state = copy.deepcopy(self._reset_rng)
            other._reset_episode(dict(self._reset_options), self._reset_prior)
            for action in self._actions:
                other._step_checked(*action)
        other.np_random.bit_generator.state = copy.deepcopy(self.np_random.bit_generator.state)
        return other

    def __reduce_ex__(self, protocol):
        raise AdoGymError(
            "an ADOOffroadEnv holds a live PyBullet simulation and cannot be pickled; "
            "pickle its kwargs and make a new env, or use copy.deepcopy / env.snapshot()"
        )


def take(env) -> EnvSnapshot:
    """The snapshot of ``env`` (an ``ADOOffroadEnv`` after ``reset``) now."""
    loop = env._loop
    return EnvSnapshot(
        owner=id(env),
        episode=env._episodes,
        time_s=loop.world.time,
        decisions=len(env._actions),
        loop=loop.get_state(),
        bookkeeping={k: copy.deepcopy(getattr(env, k)) for k in BOOKKEEPING},
        rng=copy.deepcopy(env.np_random.bit_generator.state),
        reset_rng=copy.deepcopy(env._reset_rng),
        options=dict(env._reset_options),
        prior=env._reset_prior,
        actions=tuple(env._actions),
        exact=env._exact_line,
        vehicle=loop.world.state(),
    )


def restore(env, snap: EnvSnapshot, exact: bool = True) -> None:
    """Put ``env`` back to ``snap`` (exactly by re-simulation, or fast; module docstring).

    Raises:
        AdoGymError: not a snapshot of this env's current episode (fast restore), a
            snapshot an exact restore cannot reproduce, or a re-simulation that missed.
    """
    if not isinstance(snap, EnvSnapshot) or snap.owner != id(env):
        raise AdoGymError(f"restore needs a snapshot taken by this env, got {type(snap).__name__}")
    if exact:
        _resimulate(env, snap)
        return
    if snap.episode != env._episodes:
        raise AdoGymError(
            f"this snapshot is of episode {snap.episode}, the env is in episode "
            f"{env._episodes}: restore it with exact=True (re-simulation)"
        )
    env._loop.set_state(snap.loop)
    _set_env_state(env, snap)
    env._exact_line = False


def release(env, snap: EnvSnapshot) -> None:
    """Free the snapshot's copy of the Bullet state (a fast restore needs it)."""
    if env._loop is not None:
        env._loop.world.release_state(snap.loop["world"])


def _set_env_state(env, snap: EnvSnapshot) -> None:
    for k, v in snap.bookkeeping.items():
        setattr(env, k, copy.deepcopy(v))
    env.np_random.bit_generator.state = copy.deepcopy(snap.rng)
    env._actions = list(snap.actions)
    env._reset_rng = copy.deepcopy(snap.reset_rng)
    env._reset_options = dict(snap.options)
    env._reset_prior = snap.prior


def _resimulate(env, snap: EnvSnapshot) -> None:
    """Reset with the recorded ``np_random`` state and options, replay the actions, check
    that the result is the snapshot; then refresh the snapshot's Bullet state (the reset
    dropped it) so that fast restores of it work again."""
    if not snap.exact:
        raise AdoGymError(
            "this snapshot was taken after a restore with exact=False, which re-simulation "
            "cannot reproduce; restore it with exact=False, or take snapshots on a line "
            "that was only ever restored exactly"
        )
    if not latency_mode(env.config.latency).reproducible:
        raise AdoGymError(
            f"an exact restore re-simulates the episode, which latency={env.config.latency!r} "
            "does not reproduce (its charges vary from run to run); use a deterministic "
            "latency (e.g. 'jetson') or exact=False"
        )
    env.np_random.bit_generator.state = copy.deepcopy(snap.reset_rng)
    env._reset_episode(dict(snap.options), snap.prior)
    for action in snap.actions:
        env._step_checked(*action)
    if not (
        env._loop.world.time == snap.time_s
        and np.array_equal(env._loop.world.state(), snap.vehicle)
        and env.np_random.bit_generator.state == snap.rng
    ):
        raise AdoGymError(
            f"re-simulating {len(snap.actions)} decisions did not reproduce the snapshot at "
            f"{snap.time_s:.2f} s (was the env's configuration changed?); restore with "
            "exact=False"
        )
    snap.loop = env._loop.get_state()
    snap.episode = env._episodes
