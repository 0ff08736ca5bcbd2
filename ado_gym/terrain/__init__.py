"""Courses in pure numpy: height fields, terrain classes, reference paths, top-down pictures."""
