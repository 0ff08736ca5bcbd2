import subprocess
import sys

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
    runs = [subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                           check=True).stdout.strip() for _ in range(8)]
    assert runs == ["1"] * 8
