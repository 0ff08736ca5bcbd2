"""PyBullet world: the only subpackage that imports pybullet.

Owns ``World`` (physics at 240 Hz, control at 50 Hz), the crawler (``vehicle``, URDF in
``assets/``), per-wheel terrain physics (``wheel_terrain``), the terrain body, the camera
and the calibration drives of ``ado-gym terrain-physics``. May import ``config`` and
``terrain``; nothing above.
"""
