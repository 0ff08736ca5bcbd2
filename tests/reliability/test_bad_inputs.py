"""Every bad input of ``benchmarks/bad_inputs.py`` (the table in docs/reliability.md) as a test.

Each case must end in a one-line ``AdoGymError`` or, where the case allows it, a result
checked to be safe; no case may run code planted in a file. The corruption suite
truncates and bit-flips every shipped artefact; the signal cases kill running batches
and look for orphaned workers.
"""

import atexit
import os
import shutil
import sys
import tempfile

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, os.pardir, "benchmarks"))
import bad_inputs  # noqa: E402

from ado_gym.errors import AdoGymError  # noqa: E402

_SCRATCH = tempfile.mkdtemp(prefix="ado-gym-bad-inputs-")
atexit.register(shutil.rmtree, _SCRATCH, True)
_FIXTURES = os.path.join(_SCRATCH, "fixtures")
bad_inputs.make_fixtures(_FIXTURES)
CASES = bad_inputs.all_cases(_FIXTURES)


def _param(case):
    """A case; one whose fix belongs to another module is an expected failure until it lands
    (strict: the test fails once it passes, so the mark is removed)."""
    marks = (
        [pytest.mark.xfail(strict=True, reason=f"fixed in {case.pending}")] if case.pending else []
    )
    return pytest.param(case, id=f"{case.group}: {case.name}", marks=marks)


@pytest.mark.parametrize("case", [_param(c) for c in CASES])
def test_bad_input_ends_in_a_clear_error(case):
    outcome = bad_inputs.run_case(case, _SCRATCH)
    assert not outcome.code_ran, f"code from the file ran: {outcome.detail}"
    allowed = ("clear", "safe") if case.may_pass else ("clear",)
    assert outcome.kind in allowed, outcome.detail


def test_the_planted_payload_is_live_and_only_trust_runs_it(tmp_path):
    """The crafted zip really carries code: SB3's load runs it once the user trusts the file
    (so the refusals above are what kept it from running)."""
    from ado_gym.policies.base import make_selector

    marker = tmp_path / "ran"
    evil = bad_inputs.evil_sb3_zip(str(tmp_path / "evil.zip"), str(marker))
    with pytest.raises(AdoGymError, match="refused"):
        make_selector(f"ppo:{evil}")
    assert not marker.exists()
    with pytest.raises(AdoGymError, match="not a readable ppo model"):
        make_selector(f"ppo:path={evil},trust=1")
    assert marker.exists()


def test_the_corruption_suite_covers_every_shipped_artefact():
    groups = {c.group for c in CASES if c.group.startswith("Corrupt files: ")}
    for name in (
        "M2 weights",
        "M3 weights",
        "perception parameters",
        "competence map",
        "latency profile",
        "PPO selector",
        "episode log",
        "dataset",
    ):
        assert any(name in g for g in groups), name
    flips = [c for c in CASES if "flipped" in c.name]
    assert len(flips) >= 8 * 30
