"""Planning: MPPI over any kinodynamic model, its costs and the closed loop.

Owns ``MPPIConfig`` and the presets (``config``, torch-free), the batched MPPI planner
(``mppi``), the path-following costs (``costs``), the reference path and its distance
field (``path``) and one control cycle of world + planner (``closed_loop``). May import
layers 0-3 (``config``, ``io``, ``numerics``, ``terrain``, ``sim``, ``dynamics``,
``perception``); nothing above.
"""
