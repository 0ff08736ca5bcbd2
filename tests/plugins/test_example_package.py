"""The worked example's package (``examples/ado_plugins``, docs/plugins.md) as a user loads it."""

import pathlib

from ado_gym.policies.base import make_selector

EXAMPLES = pathlib.Path(__file__).resolve().parents[2] / "examples"


def test_the_sticky_selector_scores_with_ados_default_weights(monkeypatch):
    # its table rows are compared with ado-proactive's, so it must not keep weights of its own
    monkeypatch.syspath_prepend(str(EXAMPLES))
    sticky = make_selector("ado_plugins.selectors:StickySelector:margin=0.2")
    ado = make_selector("ado-proactive")
    assert (sticky.ado.alpha, sticky.ado.beta, sticky.ado.gamma) == (ado.alpha, ado.beta, ado.gamma)
    assert sticky.name == "sticky:margin=0.2"
