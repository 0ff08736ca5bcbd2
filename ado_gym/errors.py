"""The project's error types: everything a user can cause raises an ``AdoGymError``.

The ``ado-gym`` command prints an ``AdoGymError``'s message as one line and exits with
status 2; a traceback means a bug. Messages name the bad input (a key, a value, a file)
and say what to do, e.g. which command rebuilds a corrupt file.

``AdoGymError`` subclasses ``ValueError`` so that code (and tests) that catch bad input as
``ValueError`` keep working.
"""

from __future__ import annotations


class AdoGymError(ValueError):
    """Bad input: a value, a configuration, a file or a command-line option."""


class ConfigError(AdoGymError):
    """A configuration value or key is invalid (env kwargs, selector parameters, presets)."""


class ArtifactError(AdoGymError):
    """A file the package reads (weights, perception parameters, competence map, latency
    profile, policy, dataset, log) is missing, corrupt, of the wrong shape or untrusted."""
