"""The envs a batch worker keeps between episodes, and closes when it is done with them.

Building an env (the model library, the world, the course) takes seconds, an episode
often less, so a worker process builds one env per (env id, kwargs) and reuses it for
every episode it runs (a reset re-seeds everything an episode draws, so a reused env
gives the same episode as a new one). ``EnvPool`` holds them; ``close()``, or leaving
its ``with`` block, closes every env (each owns a PyBullet client and its memory).
"""

from __future__ import annotations

import json

from ado_gym.errors import AdoGymError


class EnvPool:
    """Envs by (registered env id, ``gym.make`` kwargs as a JSON object string).

    Every env is made with ``counterfactuals=True`` unless the kwargs say otherwise:
    every model is then replayed on every window, so the logs hold what a dataset for
    the log-replay env needs (``ado-gym dataset``); the episodes are the same.
    """

    def __init__(self) -> None:
        self._envs: dict[tuple[str, str], object] = {}
        self._closed = False

    def get(self, env_id: str, kwargs_json: str = "{}"):
        """The pool's env for ``env_id`` and ``kwargs_json``, made at the first request.

        Raises:
            AdoGymError: the pool is closed.
        """
        if self._closed:
            raise AdoGymError("this env pool is closed; make a new EnvPool")
        key = (env_id, kwargs_json)
        if key not in self._envs:
            import gymnasium as gym

            import ado_gym  # noqa: F401 - registers the ids in a fresh worker process

            kwargs = {"counterfactuals": True, **json.loads(kwargs_json)}
            self._envs[key] = gym.make(env_id, **kwargs)
        return self._envs[key]

    def __len__(self) -> int:
        return len(self._envs)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Close every env of the pool (each one even if another's close fails); safe to
        call twice."""
        self._closed = True
        envs, self._envs = list(self._envs.values()), {}
        errors = []
        for env in envs:
            try:
                env.close()
            except Exception as exc:  # noqa: BLE001 - close the others, then report it
                errors.append(exc)
        if errors:
            raise errors[0]

    def __enter__(self) -> EnvPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
