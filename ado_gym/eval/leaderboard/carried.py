"""The carried bandits' online training: one episode per training course, in order, with
the bandit's statistics carried from one episode to the next (``policies.carried``).

Under ``OUT/train/carried/``:

- ``<bandit>.npz``: the state after every training course (the board's row loads it);
  ``<bandit>.json``: each training episode's metrics and wall time (the row's budget);
- ``<bandit>/after_<k>.npz``: the state after the first k episodes (k = 1 ..), which the
  learning curves evaluate (``eval.leaderboard.curves``).

Episodes are deterministic (the episode seed is the course seed, the env is built anew
for each course), so the state after k episodes is a function of the first k courses:
``carried_prefix`` re-trains it, one episode at a time and resumable, for a board folder
whose training kept only the final states.
"""

from __future__ import annotations

import json
import os
import tempfile
import time

from ado_gym.backends import run_tasks
from ado_gym.eval.leaderboard.protocol import Protocol
from ado_gym.io import atomic_write_bytes, atomic_write_text
from ado_gym.policies.base import make_selector


def _train_carried(task: tuple) -> tuple[list[bytes], list[dict]]:
    """One carried bandit over the given courses in order, in one process, from a saved
    state (bytes) or from scratch (None): returns the state file's bytes after each
    episode and each episode's metrics with wall time."""
    import gymnasium as gym

    import ado_gym  # noqa: F401 - registers the ids in a fresh process
    from ado_gym.eval.runner import run_episode

    env_id, kwargs_by_course, bandit, start = task
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "state.npz")
        spec = f"carried:inner={bandit}"
        if start is not None:
            with open(path, "wb") as fh:
                fh.write(start)
            spec += f",state={path}"
        selector = make_selector(spec)
        states, episodes = [], []
        for course, kwargs in kwargs_by_course:
            env = gym.make(env_id, **kwargs)
            t0 = time.perf_counter()
            record = run_episode(env, selector, seed=course)
            episodes.append({"metrics": record.metrics, "wall_s": time.perf_counter() - t0})
            env.close()
            selector.save_state(path)
            with open(path, "rb") as fh:
                states.append(fh.read())
        return states, episodes


def training_kwargs(p: Protocol, prior: str) -> tuple[tuple[int, dict], ...]:
    """(course, env kwargs) of each training course, in order: the board's prior in the
    observation."""
    env = {"competence_prior": prior, "eta": p.eta}
    return tuple((c, {**p.course_kwargs("train", c), **env}) for c in p.train)


def prefix_path(folder: str, bandit: str, k: int) -> str:
    """The state file after ``k`` training episodes under ``folder``."""
    return os.path.abspath(os.path.join(folder, bandit, f"after_{k}.npz"))


def train_carried(p: Protocol, out: str, prior: str, workers, backend, address) -> dict:
    """Each of ``p.carried`` learns online, one episode per training course with the
    board's prior in its observation; returns {bandit: final state path}. A bandit whose
    final state file exists is not trained again."""
    folder = os.path.join(out, "train", "carried")
    kwargs = training_kwargs(p, prior)
    paths = {b: os.path.abspath(os.path.join(folder, f"{b}.npz")) for b in p.carried}
    todo = [b for b in p.carried if not os.path.exists(paths[b])]

    def done(i: int, result) -> None:
        states, episodes = result
        os.makedirs(os.path.join(folder, todo[i]), exist_ok=True)
        for k, state in enumerate(states, 1):
            atomic_write_bytes(prefix_path(folder, todo[i], k), state)
        atomic_write_text(
            os.path.join(folder, f"{todo[i]}.json"), json.dumps(episodes, indent=1) + "\n"
        )
        atomic_write_bytes(paths[todo[i]], states[-1])  # last: its presence means finished

    if todo:
        os.makedirs(folder, exist_ok=True)
        run_tasks(
            _train_carried,
            [(p.env_id, kwargs, b, None) for b in todo],
            workers,
            backend=backend,
            address=address,
            on_result=done,
            what="carried bandits",
        )
    return paths


def prefix_plan(p: Protocol, out: str, sizes) -> tuple[dict[tuple[str, int], str], dict]:
    """Where each carried bandit's state after k training episodes is, for each k of
    ``sizes``, and what must be re-trained for it; reads nothing but file names.

    Returns:
        ({(bandit, k): state path}, {bandit: episodes to re-train up to}): the training's
        own files if it wrote them, the final state for k = all training courses, else
        a file under ``OUT/curves/carried/`` (``carried_prefix`` makes it).
    """
    train = os.path.join(out, "train", "carried")
    retrain = os.path.join(out, "curves", "carried")
    paths: dict[tuple[str, int], str] = {}
    need: dict[str, int] = {}
    for b in p.carried:
        for k in sizes:
            own = prefix_path(train, b, k)
            if os.path.exists(own):
                paths[b, k] = own
            elif k == len(p.train):
                paths[b, k] = os.path.abspath(os.path.join(train, f"{b}.npz"))
            else:
                paths[b, k] = prefix_path(retrain, b, k)
                need[b] = max(need.get(b, 0), k)
    return paths, need


def carried_prefix(
    p: Protocol, out: str, prior: str, sizes, workers, backend, address
) -> dict[tuple[str, int], str]:
    """{(bandit, k): state path} after the first k training episodes, for each k of
    ``sizes`` (``prefix_plan``), re-training what is missing under
    ``OUT/curves/carried/`` with the same env kwargs and seeds as the training (so the
    same states): one episode per round for every bandit that needs it, each state
    written as it arrives (a rerun resumes there)."""
    retrain = os.path.join(out, "curves", "carried")
    kwargs = training_kwargs(p, prior)
    paths, need = prefix_plan(p, out, sizes)
    for k in range(1, max(need.values(), default=0) + 1):
        todo = [
            b for b, n in need.items() if n >= k and not os.path.exists(prefix_path(retrain, b, k))
        ]
        if not todo:
            continue
        tasks = [
            (
                p.env_id,
                kwargs[k - 1 : k],
                b,
                _read(prefix_path(retrain, b, k - 1)) if k > 1 else None,
            )
            for b in todo
        ]

        def done(i: int, result, k=k, todo=todo) -> None:
            states, episodes = result
            os.makedirs(os.path.join(retrain, todo[i]), exist_ok=True)
            atomic_write_text(
                os.path.join(retrain, todo[i], f"after_{k}.json"),
                json.dumps(episodes[0], indent=1) + "\n",
            )
            atomic_write_bytes(prefix_path(retrain, todo[i], k), states[0])  # last: it is done

        run_tasks(
            _train_carried,
            tasks,
            workers,
            backend=backend,
            address=address,
            on_result=done,
            what="carried-bandit prefixes",
        )
    return paths


def _read(path: str) -> bytes:
    with open(path, "rb") as fh:
        return fh.read()
