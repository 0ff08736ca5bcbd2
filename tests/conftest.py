"""Settings of every test process: one torch thread, derandomised hypothesis.

The suite runs on two pytest-xdist workers (``-n 2`` in pyproject's addopts), one
process per core on two cores, so each pins torch, OpenMP and MKL to one thread as the
package's own worker pools do (``workers.one_thread``); more would oversubscribe the
cores.

Hypothesis runs the ``ado-gym`` profile: derandomised (the examples are a function of
each test, the same on every run and machine, so a failure reproduces and CI does not
flake) and without an example database; its other files (caches) go to the temporary
folder, one per xdist worker, so nothing is written into the repository.
``HYPOTHESIS_PROFILE=explore`` draws fresh random examples, with the failing one printed
for ``@reproduce_failure``.
"""

import os
import tempfile

from ado_gym.workers import one_thread

one_thread()  # before torch loads: it reads OMP_NUM_THREADS then
# hypothesis reads it at its first cache access, after this file is loaded
_STORAGE = os.path.join(
    tempfile.gettempdir(), f"ado-gym-hypothesis-{os.environ.get('PYTEST_XDIST_WORKER', 'main')}"
)
os.environ["HYPOTHESIS_STORAGE_DIRECTORY"] = _STORAGE

import torch  # noqa: E402
from hypothesis import settings  # noqa: E402

torch.set_num_threads(1)

settings.register_profile("ado-gym", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, database=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ado-gym"))
