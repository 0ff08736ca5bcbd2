"""ado-gym: a Gymnasium benchmark for model selection in model predictive control.

``import ado_gym`` registers the environments (``ENV_IDS``); heavy modules
(torch, pybullet, cv2) load only when an env or a command needs them.
"""

__version__ = "0.1.0"

#: Registered env ids and their fixed kwargs. Bump the version when dynamics,
#: reward or observation change. The step limit follows ``max_seconds`` (the env's
#: ``max_episode_steps``), so no ``TimeLimit`` is registered.
ENV_SPECS = {
    "ADOOffroad-v0": {"course": "testbed", "planner": "paper", "perception": "camera"},
    "ADOOffroadProcedural-v0": {"course": "procedural", "planner": "paper", "perception": "camera"},
    "ADOOffroadFast-v0": {
        "course": "testbed",
        "planner": "fast",
        "perception": "privileged",
        "decision_every": 10,
        "max_seconds": 90.0,
    },
}
ENV_IDS = tuple(ENV_SPECS)
#: The log-replay env (``envs.replay``): recorded episodes of the envs above, replayed
#: for offline RL; its kwargs are ``ReplayConfig``'s (``dataset``, ``reward``).
REPLAY_ENV_IDS = ("ADOOffroadReplay-v0",)


def register_envs() -> None:
    """Register ``ENV_IDS`` with Gymnasium (idempotent)."""
    import gymnasium as gym

    for env_id, kwargs in ENV_SPECS.items():
        if env_id not in gym.registry:
            gym.register(
                env_id, entry_point="ado_gym.envs.ado_offroad:ADOOffroadEnv", kwargs=dict(kwargs)
            )
    for env_id in REPLAY_ENV_IDS:
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="ado_gym.envs.replay:ADOOffroadReplayEnv")


try:  # registering needs only gymnasium, which is a dependency
    register_envs()
except ImportError:  # pragma: no cover - gymnasium missing: the CLI still works
    pass
