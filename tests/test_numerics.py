import math
import os
import platform
import subprocess
import sys

import pytest
import torch

# A fresh process: the first threaded call of a transcendental op, against a second one.
SCRIPT = """
import torch
import ado_gym.dynamics.terrain_map  # the torch-based modules warm the vector math up
torch.set_num_threads(2)
x = torch.rand(5120, generator=torch.Generator().manual_seed(0)) - 0.5
first = torch.tan(x)  # 5120 floats: split across both threads
print(int(torch.equal(first, torch.tan(x))))
"""


def test_the_first_threaded_math_call_of_a_process_agrees_with_later_ones():
    # Without ado_gym.numerics' warm-up, 5 of 40 fresh processes disagreed, so 8 runs
    # catch a regression about two times in three; with it, 0 of 40 disagreed.
    runs = [
        subprocess.run(
            [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True
        ).stdout.strip()
        for _ in range(8)
    ]
    assert runs == ["1"] * 8


# A fresh process frees a 12 MB tensor (below the opt-in 16 MB mmap threshold; under
# glibc's defaults here an mmap) and prints how much freed memory the heap keeps
# (mallinfo2's fordblks, MB) and what keep_freed_memory returned.
MALLOC_SCRIPT = """
import ctypes
import torch
import ado_gym.dynamics.terrain_map  # the torch-based modules set malloc up
from ado_gym.numerics import keep_freed_memory

class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena ordblks smblks hblks hblkhd usmblks "
                                               "fsmblks uordblks fordblks keepcost").split()]

libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = Info
x = torch.ones(3 << 20)
del x
print(keep_freed_memory(), libc.mallinfo2().fordblks >> 20)
"""


def run_malloc_script(**env) -> tuple[str, int]:
    clean = {
        k: v for k, v in os.environ.items() if k != "ADO_GYM_MALLOC" and not k.startswith("MALLOC_")
    }
    out = subprocess.run(
        [sys.executable, "-c", MALLOC_SCRIPT],
        capture_output=True,
        text=True,
        check=True,
        env={**clean, **env},
    ).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc only")
def test_freed_tensors_stay_in_the_heap_for_reuse_when_asked():
    kept, free_mb = run_malloc_script(ADO_GYM_MALLOC="keep")
    assert kept == "True" and free_mb >= 12


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc only")
@pytest.mark.parametrize(
    "env", [{}, {"ADO_GYM_MALLOC": "default"}, {"ADO_GYM_MALLOC": "keep", "MALLOC_TOP_PAD_": "0"}]
)
def test_malloc_defaults_unless_asked_or_when_the_user_tunes_malloc(env):
    kept, free_mb = run_malloc_script(**env)
    # the 12 MB block was an mmap, handed back when freed
    assert kept == "False" and free_mb < 12


def test_drop_negligible_zeroes_only_the_tiny_weights():
    from ado_gym.numerics import NEGLIGIBLE_WEIGHT, drop_negligible

    w = torch.tensor([0.5, -0.25, 2e-20, -3e-21, 1e-39, 0.0, 1e-12])
    assert NEGLIGIBLE_WEIGHT == 1e-20
    assert drop_negligible(w).tolist() == [0.5, -0.25, w[2].item(), 0.0, 0.0, 0.0, w[6].item()]


def test_the_steer_lag_filter_has_no_subnormal_making_weights_and_keeps_its_means():
    """The fast steer lag's far weights (down to 1e-45) are dropped, and the step means still
    equal the float64 recursion they discretise."""
    from ado_gym.config import DynamicsConfig
    from ado_gym.dynamics.base import _lag_filter, first_order_lag

    cfg = DynamicsConfig()
    means_t, q = _lag_filter(30, cfg.steer_lag, cfg.dt)
    nonzero = torch.cat([means_t[means_t != 0].abs(), q[q != 0].abs()])
    assert nonzero.min() >= 1e-20
    assert (means_t == 0).sum() > 435  # the upper triangle, and the dropped far weights
    target = torch.rand(64, 30, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    start = torch.rand(64, 1, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    a = math.exp(-cfg.dt / cfg.steer_lag)
    m = cfg.steer_lag / cfg.dt * (1 - a)
    y, expected = start[:, 0], []
    for k in range(30):  # step mean, then the value at the step's end
        expected.append(target[:, k] + m * (y - target[:, k]))
        y = a * y + (1 - a) * target[:, k]
    got = first_order_lag(target.float(), start.float(), cfg.steer_lag, cfg.dt)
    assert torch.allclose(got.double(), torch.stack(expected, 1), atol=1e-6)


@pytest.mark.parametrize(
    ("value", "fast"), [(None, True), ("1", True), ("0", False), ("off", False), ("maybe", True)]
)
def test_the_fused_rollouts_are_the_default_and_zero_turns_them_off(value, fast):
    env = {k: v for k, v in os.environ.items() if k != "ADO_GYM_FAST_ROLLOUTS"}
    if value is not None:
        env["ADO_GYM_FAST_ROLLOUTS"] = value
    code = "import ado_gym.numerics as n; print(n.FAST_ROLLOUTS)"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == str(fast)
    # a value that is neither says so in one warning line and stays on
    assert ("neither 0 nor 1" in out.stderr) == (value == "maybe")
