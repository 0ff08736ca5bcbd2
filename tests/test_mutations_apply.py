"""Every mutation of ``benchmarks/mutations.py`` still applies: its text occurs exactly once
in the file it mutates, so a refactor that moves the code it targets fails here, not
silently in a benchmark run (``python benchmarks/mutations.py`` checks that each is
killed)."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import mutations  # noqa: E402


@pytest.mark.parametrize("name", sorted(mutations.MUTATIONS))
def test_the_mutation_still_applies(name):
    m = mutations.MUTATIONS[name]
    with open(os.path.join(ROOT, m.path)) as fh:
        assert fh.read().count(m.old) == 1, f"{name}: update its text in benchmarks/mutations.py"
    assert all(os.path.isfile(os.path.join(ROOT, t.split("::")[0])) for t in m.tests)
