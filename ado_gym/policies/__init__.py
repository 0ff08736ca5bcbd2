"""Selectors: what picks the model for the next env step.

Owns the ``Selector`` protocol and the registry of entry-point strings (``base``), the
fixed baselines (``fixed``), ADO's argmin from the observation (``ado``), the bandits and
the closed-loop oracle (``bandits``), a bandit's statistics carried across episodes
(``carried``), the supervised selector (``supervised``) and its shipped copy ``learned``
(``learned``), SB3 policies (``sb3``, their pickle-free files ``policy_file``) and the
reader of ``sweep.json`` (``operating_point``). May import layers 0-6 (the observation layout of
``envs.observation``, the scores of ``orchestration.score``); nothing above.
"""
