"""Courses in pure numpy: height fields, terrain classes, reference paths, top-down pictures.

Owns ``Course``, the named and procedural courses, the terrain classes and their physics
parameters, textures and the top-down renderer (with the model colours ``MODEL_RGB``).
May import ``config`` and ``io``; nothing above.
"""
