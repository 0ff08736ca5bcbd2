"""The selector leaderboard: every selector trains on the training split and meets ADO on
held-out test courses (``ado-gym leaderboard``; docs/leaderboard.md).

``protocol``: the phases' courses and the board's rows; ``run``: the phases;
``table``: the ranked table, its files and its figure.
"""

from ado_gym.eval.leaderboard.protocol import PROTOCOLS, TEST_COURSES, Protocol, Row
from ado_gym.eval.leaderboard.run import REFERENCE, leaderboard

__all__ = ["PROTOCOLS", "REFERENCE", "TEST_COURSES", "Protocol", "Row", "leaderboard"]
