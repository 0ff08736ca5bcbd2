"""PyBullet world: the only subpackage that imports pybullet."""
