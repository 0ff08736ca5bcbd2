"""Kinodynamic models: the protocol, the state layout, the terrain map, M1, M2, M3, weights.

Owns ``KinodynamicModel`` (``rollout(x0 (K, 12), controls (K, H, 2), terrain) -> (K, H + 1,
12)``), the state layout (``base.STATE_FIELDS`` and the named indices ``X ... WZ``),
``TerrainMap`` (the map the models and the planner read), the model registry and the
library built from model specs, M1-M3 or plug-ins (``library.load_library``), the protocol
probe every model passes when it is built (``probe``), and the weight files (``weights``:
``.npz``, no pickle).
May import the foundation (``config``, ``io``, ``numerics``, ``errors``, ``entry_points``)
and ``terrain``; nothing above.
"""
