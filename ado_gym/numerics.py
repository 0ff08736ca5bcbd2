"""Numerics of the torch code: process set-up (vector math, malloc) and weights without subnormals.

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

With ``ADO_GYM_MALLOC=keep`` in the environment, the same import also calls
``keep_freed_memory``, which makes glibc's malloc keep the memory torch frees
instead of handing it back to the kernel. It is opt-in because it changes the
allocator of the whole process, which is the application's business, not a
library's. A planning call allocates and frees a few hundred tensors of
0.1-3 MB (K x H floats and the (K, H + 1, 12) states). With glibc's defaults,
blocks above its mmap threshold (128 KB, raised on the fly up to the largest block
freed so far) are fresh mmaps, and freed space at the top of the heap beyond twice
that threshold is trimmed, so the next call may page-fault the same memory back in.
How much that costs depends on what the process allocated before
(``benchmarks/bench_malloc.py`` measures both settings in fresh processes). The
thresholds are small on purpose: a 256 MB trim threshold was as fast but kept far
more memory resident in the env.

``drop_negligible`` is for the weights of weighted sums (the lag filters, MPPI's
softmax): it zeroes the weights whose products would be subnormal floats.
``cached_constants`` caches the constant tensors the models and the planner build
(filter matrices, projections, interpolation weights); ``recorded_by_autograd`` tells
the in-place fast paths when autograd would record them.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import platform
import sys

import torch

#: glibc ``mallopt`` parameters (malloc.h) and the values ``keep_freed_memory`` sets.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: Blocks below this come from the heap, which reuses them (bytes).
MMAP_THRESHOLD = 16 << 20
#: Free space at the top of the heap is returned to the kernel only beyond this (bytes).
TRIM_THRESHOLD = 32 << 20
#: ``ADO_GYM_MALLOC=keep`` turns ``keep_freed_memory`` on when the models load.
MALLOC_ENV = "ADO_GYM_MALLOC"


def _fast_rollouts_setting(value: str | None) -> bool:
    """``ADO_GYM_FAST_ROLLOUTS`` read: ``0`` (or false, no, off) is off; unset, ``1`` (or
    true, yes, on) is on; anything else warns in one line and stays on."""
    word = (value or "1").strip().lower()
    if word in ("0", "false", "no", "off"):
        return False
    if word not in ("1", "true", "yes", "on"):
        # one line on stderr at import (a warning would print its source line too)
        print(
            f"ado-gym: ADO_GYM_FAST_ROLLOUTS={value!r} is neither 0 nor 1: the fused rollouts "
            "stay on (set it to 0 for the eager ones)",
            file=sys.stderr,
        )
    return True


#: The fused rollouts of M2 and M3 (``dynamics/fused.py``), read only by ``fused.available``:
#: on by default. ``ADO_GYM_FAST_ROLLOUTS=0`` in the environment sets it False at import
#: (the eager rollouts, whose values differ from the fused ones in the last bits, so an
#: episode's trajectory differs slightly: the results in ``results/`` that say so were
#: computed with them); code may also assign it at run time.
FAST_ROLLOUTS = _fast_rollouts_setting(os.environ.get("ADO_GYM_FAST_ROLLOUTS"))

#: Weights below this are dropped by ``drop_negligible``.
NEGLIGIBLE_WEIGHT = 1e-20


def drop_negligible(weights: torch.Tensor) -> torch.Tensor:
    """``weights`` with entries of magnitude below ``NEGLIGIBLE_WEIGHT`` set to 0.

    For the weights of a weighted sum (a lag filter's matrix, MPPI's softmax)
    whose tiny entries would make float32 subnormals (below 1.2e-38): x86 works
    on those in microcode, many times slower than on normal floats. The steer
    lag's (2000 x 30) @ (30 x 30) product took 0.34 ms against the speed lag's
    0.05 ms, whose weights are all above 1e-12; about 5 % of MPPI's 2000 softmax
    weights are subnormal in a typical call. A weight under 1e-20 moves its sum by
    less than 1e-20 of the term it weighs, far below float32's resolution (1.2e-7)
    of any sum of order 1e-12 or more, so the results are unchanged (bit for bit
    on the rollouts and planning calls checked, see the tests).
    """
    return weights.masked_fill(weights.abs() < NEGLIGIBLE_WEIGHT, 0.0)


def cached_constants(maxsize: int):
    """``functools.lru_cache`` for functions that build constant tensors, per device.

    The decorated function takes a keyword ``device`` (default ``"cpu"``) besides its own
    arguments. Its tensors are always built on the CPU (whatever torch's default device),
    so they are the same numbers on every device, and a copy is moved once to each other
    device it is asked for and cached there too. They are built outside inference mode
    whatever the caller's mode: one built first under the planner's ``inference_mode``
    would otherwise be an inference tensor, which autograd (training) refuses to save for
    backward. Callers must not modify the returned tensors. ``cache_clear()`` empties both
    caches.
    """

    def wrap(build):
        @functools.lru_cache(maxsize=maxsize)
        def on_cpu(*args):
            with torch.inference_mode(False), torch.device("cpu"):
                return build(*args)

        @functools.lru_cache(maxsize=maxsize)
        def on_device(device: torch.device, *args):
            with torch.inference_mode(False):
                return _moved(on_cpu(*args), device)

        @functools.wraps(build)
        def cached(*args, device="cpu"):
            device = torch.device(device)
            return on_cpu(*args) if device.type == "cpu" else on_device(device, *args)

        def cache_clear() -> None:
            on_cpu.cache_clear()
            on_device.cache_clear()

        cached.cache_clear = cache_clear
        return cached

    return wrap


def is_on(tensor: torch.Tensor, device) -> bool:
    """Whether ``tensor`` is on ``device`` (a torch device or its name; ``"cuda"`` without an
    index matches every GPU)."""
    device = torch.device(device)
    here = tensor.device
    return here.type == device.type and (device.index is None or here.index == device.index)


def _moved(value, device: torch.device):
    """A tensor, or a tuple of them, copied to ``device``."""
    if isinstance(value, tuple):
        return tuple(_moved(v, device) for v in value)
    return value.to(device)


def recorded_by_autograd(*tensors: torch.Tensor) -> bool:
    """Whether autograd would record an op on ``tensors``: grad mode is on and one of them
    requires grad (the in-place and split fast paths are skipped or refused then)."""
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


def warm_up_vector_math() -> None:
    """Run one single-threaded transcendental op (a few microseconds; harmless to repeat)."""
    torch.cos(torch.zeros(16))


@functools.cache
def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds (``MMAP_THRESHOLD``, ``TRIM_THRESHOLD``), once.

    Process-wide: the process keeps up to ``TRIM_THRESHOLD`` of freed memory for
    reuse instead of returning it. Opt-in: does nothing (returns False) unless
    ``ADO_GYM_MALLOC=keep``; also skipped off glibc, or when the user already tunes
    malloc through glibc's own ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_``
    / ``MALLOC_TOP_PAD_`` variables.

    Returns:
        True if both thresholds were set.
    """
    if os.environ.get(MALLOC_ENV, "") != "keep" or platform.libc_ver()[0] != "glibc":
        return False
    if any(
        os.environ.get(f"MALLOC_{name}_")
        for name in ("MMAP_THRESHOLD", "TRIM_THRESHOLD", "TOP_PAD")
    ):
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    # mallopt returns 1 on success; setting either threshold also stops glibc from
    # raising the mmap threshold on the fly, so both are set
    return bool(
        libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
        and libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
    )
