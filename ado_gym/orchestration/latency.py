"""Compute cost that acts on the robot: a latency per planning call.

Profiles give each model a fixed planning latency, so runs stay deterministic:

- ``jetson``: the paper's measured inference times on a Jetson Orin NX,
  M1 2.70 ms, M2 12.5 ms, M3 17.4 ms (Table I);
- ``profile:PATH``: a JSON written by ``ado-gym profile`` (median planning time
  per model measured on this machine);
- ``measured``: the wall-clock time the planning call actually took (not
  deterministic; for real-time studies);
- ``zero``: no latency and no overhead.

Each is a ``LatencyMode`` class in ``LATENCY_MODES``, the one place a mode is added.

A plug-in model's ``jetson`` figure is its declared ``latency_ms`` (the planning time
at K = 2000, H = 30 on the robot; ``dynamics.base.KinodynamicModel``); a profile must
hold every model of the library (``ado-gym profile --models ...``).

Budgets (the joint action's MPPI sample counts K and horizons H): a latency measured
per budget (``ado-gym profile --budgets``, the profile's ``budget_ms``) is used as it
is; otherwise the figure of the reference budget (K0, H0) is scaled,
``ms(K, H) = ms(K0, H0) (f + (1 - f) K H / (K0 H0))``, with ``f`` the share of a plan's
time that does not grow with K H (``FIXED_SHARE``, or the profile's own fitted
``fixed_share``). The reference is (2000, 30) for the Jetson figures and the profile's
preset for a profile.

ADO's overheads (a camera frame through perception, the replay of one model
on one window) are charged the same way: from the profile's measured medians
(the shipped ``profile.json``, written by ``ado-gym profile`` on a 2-core
CPU, for ``jetson`` too, since the paper gives no per-component figures), or
the wall clock with ``measured``. They count in the reported inference time
per cycle, as in the paper's Table I, but do not delay actuation: on the robot
they run beside the planner.
"""

from __future__ import annotations

import dataclasses
import os

from ado_gym.artifacts import read_json
from ado_gym.config import check_number
from ado_gym.errors import ArtifactError, ConfigError
from ado_gym.planning.config import PRESETS

#: The paper's Table I inference times on a Jetson Orin NX, ms, at K = 2000, H = 30.
JETSON_MS = {"M1": 2.70, "M2": 12.5, "M3": 17.4}
#: The MPPI budget (K samples, H steps) the Jetson figures were measured at.
REFERENCE_BUDGET = (2000, 30)
#: Share of a plan's time that does not grow with K H (sampling set-up, per-call and
#: per-step overheads), for scaling a latency to another budget. An assumed value: the
#: shipped profile has no per-budget times. ``ado-gym profile --budgets default`` measures
#: them and fits f by least squares (``fit_fixed_share``, M1-M3 pooled); a profile's
#: fitted ``fixed_share`` replaces this one.
FIXED_SHARE = 0.15
#: A plug-in model's replay cost per window without a declared ``replay_ms``, as a share of
#: its planning latency (the shipped profile: M1 0.11, M2 0.11, M3 0.07).
REPLAY_SHARE = 0.1
#: Measured on this project's reference machine by ``ado-gym profile``.
DEFAULT_PROFILE = os.path.join(os.path.dirname(__file__), "profile.json")


#: Told to the user whenever a profile cannot be used.
HOW_TO_REBUILD = "rewrite it with `ado-gym profile --out PATH`"
#: A latency above this (ms) is not a planning time but a corrupt profile.
MAX_MS = 60_000.0


def _in_profile(path: str) -> dict:
    """The ``check_number`` keywords of a number read from the profile at ``path``."""
    return {"error": ArtifactError, "where": f"latency profile {path}: ", "fix": HOW_TO_REBUILD}


def _ms_table(value, name: str, path: str, model_names) -> dict[str, float]:
    """``{model: ms}`` for every model of the library: finite numbers in [0, ``MAX_MS``]."""
    if not isinstance(value, dict):
        raise ArtifactError(
            f"latency profile {path}: {name} must be an object of "
            f"milliseconds per model; {HOW_TO_REBUILD}"
        )
    missing = [m for m in model_names if m not in value]
    if missing:
        raise ArtifactError(
            f"latency profile {path}: {name} has no entry for {missing}; {HOW_TO_REBUILD}"
        )
    return {
        m: check_number(f"{name}.{m}", value[m], 0.0, MAX_MS, **_in_profile(path))
        for m in model_names
    }


def budget_key(budget) -> str:
    """``(2000, 30)`` -> ``"2000x30"``, the key of a budget in a profile's ``budget_ms``."""
    return f"{int(budget[0])}x{int(budget[1])}"


def budget_scale(budget, reference, fixed_share: float = FIXED_SHARE) -> float:
    """Latency at ``budget`` (K, H) over the latency at ``reference`` (K0, H0):
    ``f + (1 - f) K H / (K0 H0)``."""
    ratio = (budget[0] * budget[1]) / (reference[0] * reference[1])
    return fixed_share + (1.0 - fixed_share) * ratio


def fit_fixed_share(budget_ms: dict, reference) -> float:
    """The f of ``budget_scale`` that best fits measured times (least squares, in [0, 1]).

    Args:
        budget_ms: {"KxH": {model: ms}}, including the reference budget's key.
        reference: (K0, H0).
    """
    ref = budget_ms[budget_key(reference)]
    num = den = 0.0
    for key, row in budget_ms.items():
        k, h = (int(v) for v in key.split("x"))
        x = k * h / (reference[0] * reference[1])
        for model, ms in row.items():
            if ref.get(model, 0) > 0:
                # ms / ref - x = f (1 - x): one regressor, no intercept
                num += (ms / ref[model] - x) * (1 - x)
                den += (1 - x) ** 2
    return min(max(num / den, 0.0), 1.0) if den > 0 else FIXED_SHARE


def _read_profile(path: str, model_names, required: bool = True) -> dict:
    """The profile's ``median_ms`` and ``overhead_ms`` for ``model_names``, validated, with
    its reference budget, ``budget_ms`` and ``fixed_share`` when it has them.

    Args:
        required: every model must be in the profile; False: models it lacks are left out
            (the shipped profile's overheads, for plug-ins under ``jetson``).

    Raises:
        ArtifactError: missing or unreadable file, not an object, a section or model
            missing, or a latency that is not a finite number in [0, ``MAX_MS``] ms.
    """
    data = read_json(path, "latency profile", HOW_TO_REBUILD)
    if not isinstance(data, dict) or not isinstance(data.get("overhead_ms"), dict):
        raise ArtifactError(
            f"latency profile {path} must be a JSON object with median_ms and "
            f"overhead_ms; {HOW_TO_REBUILD}"
        )
    over = data["overhead_ms"]
    medians = data.get("median_ms")
    if not required and isinstance(medians, dict):
        model_names = [m for m in model_names if m in medians]
    preset = data.get("preset", "paper")
    if preset not in PRESETS:
        raise ArtifactError(
            f"latency profile {path}: preset must be one of {', '.join(PRESETS)}, "
            f"got {preset!r}; {HOW_TO_REBUILD}"
        )
    planner = PRESETS[preset]()
    budgets = data.get("budget_ms", {})
    if not isinstance(budgets, dict):
        raise ArtifactError(
            f"latency profile {path}: budget_ms must be an object; {HOW_TO_REBUILD}"
        )
    share = data.get("fixed_share", FIXED_SHARE)
    return {
        "reference": (planner.samples, planner.horizon),
        "fixed_share": check_number("fixed_share", share, 0.0, 1.0, **_in_profile(path)),
        "budget_ms": {
            str(key): _ms_table(row, f"budget_ms.{key}", path, model_names)
            for key, row in budgets.items()
        },
        "median_ms": _ms_table(medians, "median_ms", path, model_names),
        "overhead_ms": {
            "perception_frame": check_number(
                "overhead_ms.perception_frame",
                over.get("perception_frame"),
                0.0,
                MAX_MS,
                **_in_profile(path),
            ),
            "replay": _ms_table(over.get("replay"), "overhead_ms.replay", path, model_names),
        },
    }


@dataclasses.dataclass(frozen=True)
class Nominal:
    """A latency mode's nominal planning times.

    Attributes:
        ms: {model: ms} per plan at the ``reference`` budget.
        reference: the (K0, H0) budget ``ms`` was measured at.
        fixed_share: f of ``budget_scale``, for budgets not in ``budget_ms``.
        budget_ms: {"KxH": {model: ms}} measured per budget (used as they are).
    """

    ms: dict
    reference: tuple = REFERENCE_BUDGET
    fixed_share: float = FIXED_SHARE
    budget_ms: dict = dataclasses.field(default_factory=dict)


class LatencyMode:
    """One way of charging compute time to the robot; a ``LatencyModel`` delegates to it.

    A mode is a subclass registered in ``LATENCY_MODES`` under its spec name; with
    ``argument`` set (e.g. ``"PATH"``) its spec is ``name:ARGUMENT`` and the instance gets
    the text after the colon. The defaults: overheads from the shipped profile, no nominal
    figures, each plan charged its nominal latency and the overhead its profiled cost.

    Attributes:
        argument: what the spec's text after ``name:`` is (None: the spec is the name).
        reproducible: the same episode charges the same latencies (False: wall clock).
        charges_overhead: ADO's perception and replays are charged to the reported
            inference time.
    """

    argument: str | None = None
    reproducible = True
    charges_overhead = True

    def __init__(self, argument: str | None = None) -> None:
        #: the spec's text after ``name:`` (None without an ``argument``)
        self.value = argument

    def read_profile(self, model_names) -> dict:
        """The profile the overheads come from (``_read_profile``): the shipped one, with
        the models it lacks left out."""
        return _read_profile(DEFAULT_PROFILE, model_names, required=False)

    def nominal(self, model_names, declared: dict, profile: dict) -> Nominal | None:
        """The nominal planning times of ``model_names`` (None: the mode has none).

        Args:
            declared: {name: (latency_ms, replay_ms)} the models declare themselves.
            profile: ``read_profile``'s reading.
        """
        return None

    def plan_s(self, nominal_s: float, measured_s: float) -> float:
        """The latency (s) charged to a plan whose nominal is ``nominal_s`` (0 without
        nominal figures) and which took ``measured_s`` of wall time."""
        return nominal_s

    def overhead_s(self, charged_s: float, measured_s: float) -> float:
        """ADO's overhead (s) charged for a cycle whose profiled cost is ``charged_s`` and
        which took ``measured_s`` of wall time."""
        return charged_s


class JetsonLatency(LatencyMode):
    """The paper's Jetson Orin NX figures (``JETSON_MS``) or a plug-in's ``latency_ms``."""

    def nominal(self, model_names, declared: dict, profile: dict) -> Nominal:
        table = {}
        for m in model_names:
            ms = declared.get(m, (None, None))[0]
            table[m] = JETSON_MS.get(m) if ms is None else ms
        missing = [m for m, ms in table.items() if ms is None]
        if missing:
            raise ConfigError(
                f"latency: model(s) {missing} declare no latency_ms (ms per plan at "
                "K = 2000, H = 30 on the robot): give the class a latency_ms "
                "attribute, or use latency='profile:PATH' written by "
                "`ado-gym profile --models ...`"
            )
        return Nominal(table)


class MeasuredLatency(LatencyMode):
    """The wall time each plan and each overhead took (not reproducible)."""

    reproducible = False

    def plan_s(self, nominal_s: float, measured_s: float) -> float:
        return float(measured_s)

    def overhead_s(self, charged_s: float, measured_s: float) -> float:
        return float(measured_s)


class ZeroLatency(LatencyMode):
    """No latency and no overhead: the command acts at once."""

    charges_overhead = False

    def plan_s(self, nominal_s: float, measured_s: float) -> float:
        return 0.0

    def overhead_s(self, charged_s: float, measured_s: float) -> float:
        return 0.0


class ProfileLatency(LatencyMode):
    """A profile written by ``ado-gym profile`` (``profile:PATH``): its medians, its
    per-budget times and fitted share, and its overheads; it must hold every model."""

    argument = "PATH"

    def read_profile(self, model_names) -> dict:
        return _read_profile(self.value, model_names, required=True)

    def nominal(self, model_names, declared: dict, profile: dict) -> Nominal:
        return Nominal(
            profile["median_ms"], profile["reference"], profile["fixed_share"], profile["budget_ms"]
        )


#: The latency modes by spec name, in the order errors list them: the one place a new
#: mode (a ``LatencyMode`` subclass) is added.
LATENCY_MODES: dict[str, type[LatencyMode]] = {
    "jetson": JetsonLatency,
    "measured": MeasuredLatency,
    "zero": ZeroLatency,
    "profile": ProfileLatency,
}


def latency_mode(spec) -> LatencyMode:
    """The ``LatencyMode`` that ``spec`` (``name`` or ``name:ARGUMENT``) names.

    Raises:
        ConfigError: not a string, or not a spec of a mode of ``LATENCY_MODES``.
    """
    name, colon, value = spec.partition(":") if isinstance(spec, str) else ("", "", "")
    mode = LATENCY_MODES.get(name)
    if mode is None or bool(colon) != (mode.argument is not None) or (colon and not value):
        valid = ", ".join(
            n if m.argument is None else f"{n}:{m.argument}" for n, m in LATENCY_MODES.items()
        )
        raise ConfigError(f"latency: unknown latency model {spec!r}; valid: {valid}")
    return mode(value if colon else None)


def check_latency_spec(spec) -> str:
    """``spec`` if it names a latency mode (the file of ``profile:PATH`` is read later).

    Raises:
        ConfigError: not a string, or not one of ``LATENCY_MODES``' specs.
    """
    latency_mode(spec)
    return spec


class LatencyModel:
    """Planning latency per model (and per MPPI budget for the joint action).

    Args:
        spec: a latency mode of ``LATENCY_MODES``: ``"jetson"``, ``"measured"``, ``"zero"``
            or ``"profile:PATH"``.
        model_names: the library's model names, in action order.
        declared: {name: model} or {name: (latency_ms, replay_ms)} of models that declare
            their own figures (plug-ins: ``latency_ms``, ``replay_ms``, either may be None);
            ``for_library`` builds it from the models.
        budgets: (K, H) per budget index of the joint action (None: model selection only).

    Raises:
        ConfigError: an unknown mode, or a model without a nominal latency (``jetson``: not
            M1-M3 and no ``latency_ms``). ArtifactError: a profile that is unreadable or
            lacks a model.
    """

    def __init__(self, spec: str, model_names, declared=None, budgets=None) -> None:
        #: the ``LatencyMode`` that charges the time
        self.mode = latency_mode(spec)
        self.spec = spec
        self.model_names = tuple(model_names)
        self.budgets = None if budgets is None else tuple(tuple(map(int, b)) for b in budgets)
        declared = {name: _declared(value) for name, value in (declared or {}).items()}
        profile = self.mode.read_profile(self.model_names)
        figures = self.mode.nominal(self.model_names, declared, profile)
        #: (n,) nominal latency per model at the reference budget, s (None: the mode has none).
        self.nominal_s = (
            None if figures is None else tuple(figures.ms[m] / 1000.0 for m in self.model_names)
        )
        figures = figures or Nominal({})
        reference, share, measured = figures.reference, figures.fixed_share, figures.budget_ms
        #: (K0, H0) the nominal figures were measured at; the share f of ``budget_scale``.
        self.reference_budget, self.fixed_share = reference, share
        #: (B, n) nominal latency per budget and model, s (None without budgets).
        self.budget_s = None
        if self.budgets is not None and self.nominal_s is not None:
            self.budget_s = tuple(
                tuple(
                    measured[budget_key(b)][m] / 1000.0
                    if budget_key(b) in measured
                    else nominal * budget_scale(b, reference, share)
                    for m, nominal in zip(self.model_names, self.nominal_s, strict=True)
                )
                for b in self.budgets
            )
        over = profile["overhead_ms"]
        self.perception_frame_s = over["perception_frame"] / 1000.0
        replay = []
        for i, m in enumerate(self.model_names):
            if m in over["replay"]:
                replay.append(over["replay"][m] / 1000.0)
            elif declared.get(m, (None, None))[1] is not None:
                replay.append(declared[m][1] / 1000.0)
            else:  # a plug-in under jetson: a share of its planning time
                nominal = 0.0 if self.nominal_s is None else self.nominal_s[i]
                replay.append(REPLAY_SHARE * nominal)
        self.replay_s = tuple(replay)

    @classmethod
    def for_library(cls, spec: str, library, budgets=None) -> LatencyModel:
        """The latency model of a built library (its models' declarations included)."""
        return cls(spec, [m.name for m in library], {m.name: m for m in library}, budgets)

    def _check_budget(self, budget: int | None) -> None:
        if budget is not None and (self.budgets is None or not 0 <= budget < len(self.budgets)):
            raise ValueError(f"budget index {budget!r} out of range for budgets {self.budgets}")

    def of(self, model_index: int, measured_s: float, budget: int | None = None) -> float:
        """Latency (s) of a planning call with model ``model_index`` that took ``measured_s``,
        at budget index ``budget`` (None: the reference budget): ``LatencyMode.plan_s``."""
        return self.mode.plan_s(self.nominal(model_index, budget), measured_s)

    def overhead(self, frames: int, replayed: list[int], measured_s: float) -> float:
        """ADO's overhead (s) for ``frames`` camera frames and one replay per ``replayed``
        that took ``measured_s``: ``LatencyMode.overhead_s`` of their profiled cost."""
        charged = frames * self.perception_frame_s + sum(self.replay_s[i] for i in replayed)
        return self.mode.overhead_s(charged, measured_s)

    def nominal(self, model_index: int, budget: int | None = None) -> float:
        """Expected latency (s) of model ``model_index`` at budget index ``budget`` (None: the
        reference budget); 0 for a mode without nominal figures."""
        self._check_budget(budget)
        if self.nominal_s is None:
            return 0.0
        if budget is None:
            return self.nominal_s[model_index]
        return self.budget_s[budget][model_index]


def _declared(value) -> tuple[float | None, float | None]:
    """(latency_ms, replay_ms) of a model object or of a pair."""
    if isinstance(value, tuple):
        return value
    return getattr(value, "latency_ms", None), getattr(value, "replay_ms", None)
