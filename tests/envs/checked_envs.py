"""The envs the env tests make: registered ids, on the small flat course where the course
does not matter, and a block that fails on any warning (the checkers' verdict)."""

import gymnasium as gym

import ado_gym  # noqa: F401 - registers the ids


def make(env_id, **kw):
    return gym.make(env_id, **kw)


#: Checked on their own courses. The other ids (the same env class with another planner
#: preset or action) are checked on the small flat course: the course changes neither the
#: spaces nor the API the checkers test, and it builds in a third of the time. ``-m slow``
#: checks every id on its own course too.
OWN_COURSE = ("ADOOffroad-v0", "ADOOffroadProcedural-v0")


def checked(env_id, own_course: bool = False, **kwargs):
    """The env the checkers get: ``env_id`` (with ``kwargs``) on the flat course unless in
    OWN_COURSE."""
    if own_course or env_id in OWN_COURSE:
        return make(env_id, **kwargs)
    return make(env_id, course="flat", **kwargs)


class no_warnings:
    """Fail on any warning raised inside the block."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings(record=True)
        self.records = self._ctx.__enter__()
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        self._ctx.__exit__(*exc)
        relevant = [
            w
            for w in self.records
            if "ado_gym" in str(w.filename)
            or "gymnasium" in str(w.filename)
            or "stable_baselines3" in str(w.filename)
        ]
        assert not relevant, [str(w.message) for w in relevant]
