"""ado-gym: a Gymnasium benchmark for model selection in model predictive control.

``import ado_gym`` registers the environments (``ENV_IDS``); heavy modules
(torch, pybullet, cv2) load only when an env or a command needs them.
"""

__version__ = "0.1.0"

#: The competence prior and learning rate ADO starts from on the ids whose perception the
#: shipped prior was fitted with (camera clusters): ``hazards-train``, fitted by
#: ``ado-gym fit-prior`` to fixed-model episodes of training-split hazard courses
#: (docs/ado.md). ``competence_prior=None`` is zero-shot ADO.
SHIPPED_ADO = {"competence_prior": "hazards-train", "eta": 0.002}
#: Registered env ids and their fixed kwargs (the first release, 0.1.0, is v0). Bump the
#: version when dynamics, reward or observation change. The step limit follows
#: ``max_seconds`` (the env's ``max_episode_steps``), so no ``TimeLimit`` is registered.
ENV_SPECS = {
    "ADOOffroad-v0": {
        "course": "proving_ground",
        "planner": "paper",
        "perception": "camera",
        "start_jitter": 0.05,
        **SHIPPED_ADO,
    },
    "ADOOffroadProcedural-v0": {
        "course": "hazards",
        "planner": "paper",
        "perception": "camera",
        "start_jitter": 0.05,
        **SHIPPED_ADO,
    },
    "ADOOffroadFast-v0": {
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
JOINT_BASES = {"ADOOffroadJoint-v0": "ADOOffroad-v0", "ADOOffroadJointFast-v0": "ADOOffroadFast-v0"}
ENV_SPECS.update(
    {joint: {**ENV_SPECS[base], "budgets": "default"} for joint, base in JOINT_BASES.items()}
)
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
