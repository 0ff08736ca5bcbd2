"""Kinodynamic models: the protocol, the state layout, the terrain map, M1, M2, M3, weights.

Owns ``KinodynamicModel`` (``rollout(x0 (K, 12), controls (K, H, 2), terrain) -> (K, H + 1,
12)``), the state layout (``base.STATE_FIELDS`` and the named indices ``X ... WZ``),
``TerrainMap`` (the map the models and the planner read), the three models of the library
(``library.load_library``) and their weight files (``weights``: ``.npz``, no pickle).
May import ``config``, ``io``, ``numerics``, ``errors`` and ``terrain``; nothing above.
"""
