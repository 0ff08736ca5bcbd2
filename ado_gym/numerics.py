"""Process-wide set-up of torch's vector math, so that same seed means same episode.

On this machine (torch 2.13.0 CPU with MKL 2024.2, 2 threads), the *first*
threaded call of a transcendental op in a process, e.g. ``torch.tan`` over
5120 floats (split across the 2 threads), gave different last bits in the
second thread's half in 5 of 40 fresh processes; every later call agreed with
the others. The vector math library seems to initialise itself lazily, and the
two threads race in that first call. The benchmark's first MPPI call of a
process therefore differed by one rounding step in 9 of 198 runs, and the
episode diverged from there.

One small call on the calling thread alone (below the size at which torch
splits the work) does that initialisation up front: after it, 0 of 40 fresh
processes differed, also after raising the thread count to 4, and the env's
first planner call was the same in 40 of 40 processes. The torch-based modules
call ``warm_up_vector_math`` when they are imported (``dynamics.terrain_map``,
which every model, the planner and its cost import).
"""

from __future__ import annotations

import torch


def warm_up_vector_math() -> None:
    """Run one single-threaded transcendental op (a few microseconds; harmless to repeat)."""
    torch.cos(torch.zeros(16))
