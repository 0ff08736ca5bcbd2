"""The Gymnasium environment: ``ADOOffroadEnv``, its config and its observation layout.

Owns ``ado_offroad.ADOOffroadEnv`` (its class docstring is the env spec), ``config``
(``EnvConfig``, ``RewardConfig``: the ``gym.make`` kwargs) and ``observation`` (the Dict
layout, ``pack_competence`` / ``unpack_competence``, shared with the selectors and the
tests). May import layers 0-5; nothing above. ``import ado_gym`` registers the ids with an
entry-point string, so this package loads only when an env is made.
"""
