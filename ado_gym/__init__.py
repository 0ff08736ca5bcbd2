"""ado-gym: a Gymnasium benchmark for model selection in model predictive control.

``import ado_gym`` registers the environments (``ENV_IDS``); heavy modules
(torch, pybullet, cv2) load only when an env or a command needs them.
"""

__version__ = "0.1.0"

#: Registered env ids and their fixed kwargs. Bump the version when dynamics,
#: reward or observation change. The step limit follows ``max_seconds`` (the env's
#: ``max_episode_steps``), so no ``TimeLimit`` is registered.
ENV_SPECS = {
    "ADOOffroad-v1": {
        "course": "proving_ground",
        "planner": "paper",
        "perception": "camera",
        "start_jitter": 0.05,
    },
    "ADOOffroadProcedural-v1": {
        "course": "hazards",
        "planner": "paper",
        "perception": "camera",
        "start_jitter": 0.05,
    },
    "ADOOffroadFast-v1": {
        "course": "proving_ground",
        "planner": "fast",
        "perception": "privileged",
        "decision_every": 10,
        "start_jitter": 0.05,
    },
}
#: The joint-action variants, action (model, MPPI budget): each is its base id's env with
#: the default budgets (``planning.config.DEFAULT_BUDGETS``). The bases are a switch: the
#: ids the model-only results are reported on.
JOINT_BASES = {"ADOOffroadJoint-v1": "ADOOffroad-v1", "ADOOffroadJointFast-v1": "ADOOffroadFast-v1"}
ENV_SPECS.update(
    {joint: {**ENV_SPECS[base], "budgets": "default"} for joint, base in JOINT_BASES.items()}
)
ENV_IDS = tuple(ENV_SPECS)
#: Retired ids and the id that replaces each: ``gym.make`` of one raises an error naming it
#: (v0's flat-terrain world, where every model reached the goal, is gone: see the env's
#: Version History).
RETIRED_IDS = {
    "ADOOffroad-v0": "ADOOffroad-v1",
    "ADOOffroadProcedural-v0": "ADOOffroadProcedural-v1",
    "ADOOffroadFast-v0": "ADOOffroadFast-v1",
}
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
    for env_id, successor in RETIRED_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point="ado_gym.envs.ado_offroad:retired_env",
                kwargs={"env_id": env_id, "successor": successor},
            )
    for env_id in REPLAY_ENV_IDS:
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="ado_gym.envs.replay:ADOOffroadReplayEnv")


try:  # registering needs only gymnasium, which is a dependency
    register_envs()
except ImportError:  # pragma: no cover - gymnasium missing: the CLI still works
    pass
