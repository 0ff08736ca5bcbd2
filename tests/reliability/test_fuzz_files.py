"""The fuzz run (``benchmarks/fuzz.py``) as slow tests: seeded malformed files into every
file reader and every command that reads one, each case in its own process.

Run: ``python -m pytest tests/reliability/test_fuzz_files.py -m slow -n 0``; the cases per
target come from ``ADO_GYM_FUZZ_CASES`` (default 20), the seed from ``ADO_GYM_FUZZ_SEED``
(default 0). Every case must end in a result or one clear line (exit status 0 or 2 for a
command), with no hang over 20 s, no payload run and the previous output intact.
"""

import atexit
import os
import shutil
import sys
import tempfile

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, os.pardir, "benchmarks"))
import fuzz  # noqa: E402

CASES = int(os.environ.get("ADO_GYM_FUZZ_CASES", "20"))
SEED = int(os.environ.get("ADO_GYM_FUZZ_SEED", "0"))
TARGETS = fuzz.targets()


@pytest.fixture(scope="module")
def scratch():
    fuzz.warm()
    folder = tempfile.mkdtemp(prefix="ado-gym-fuzz-")
    atexit.register(shutil.rmtree, folder, True)
    fuzz.make_fixtures(os.path.join(folder, "fixtures"))
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(TARGETS)), ids=[t.name for t in TARGETS])
def test_malformed_files_end_in_one_line(index, scratch):
    target = TARGETS[index]
    fixtures = os.path.join(scratch, "fixtures")
    marker = os.path.join(scratch, "PAYLOAD_RAN")
    samples = target.samples(fixtures, CASES, SEED * 1000 + index, marker)
    results = [fuzz.run_case(target, i, s, fixtures, scratch) for i, s in enumerate(samples)]
    bad = [f"#{r.index} {r.how}: {r.kind}: {r.detail}" for r in results if r.kind in fuzz.FAILURES]
    assert len(results) == CASES
    assert not bad, "\n".join(bad)
