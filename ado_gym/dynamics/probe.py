"""The protocol probe: one cheap rollout that every library model must pass when it is built.

MPPI and counterfactual replay call ``rollout(x0 (K, 12), controls (K, H, 2), terrain)``
and rely on its result being a float32 (K, H + 1, 12) tensor of finite states whose
step 0 is x0, with its inputs left untouched (MPPI reuses the controls for its update).
A model that breaks any of this would fail much later, deep in a plan, or silently
steer the robot with garbage; ``probe_rollout`` checks it on a 4 x 4 m test map in a few
milliseconds and reports the first broken rule in one line.
"""

from __future__ import annotations

import torch

from ado_gym.dynamics.base import CONTROL_DIM, STATE_DIM, VX, YAW, X, Y
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.errors import ConfigError
from ado_gym.terrain.classes import N_CLASSES

#: Samples and steps of the probe rollout.
PROBE_K, PROBE_H = 4, 6
_SIDE_M, _RESOLUTION_M = 4.0, 0.05
_HINT = "see docs/plugins.md, the rollout protocol"


def probe_terrain(semantic: bool) -> TerrainMap:
    """A 4 x 4 m map (origin (0, 0), 5 cm cells) with a gentle slope and bumps, and, with
    ``semantic``, bands of every terrain class as its one-hot semantic layer."""
    n = int(round(_SIDE_M / _RESOLUTION_M)) + 1
    axis = torch.linspace(0.0, _SIDE_M, n)
    y, x = torch.meshgrid(axis, axis, indexing="ij")
    heights = 0.05 * x + 0.02 * torch.sin(3.0 * x) * torch.cos(2.0 * y)
    semantics = None
    if semantic:
        band = (x / _SIDE_M * N_CLASSES).long().clamp(max=N_CLASSES - 1)
        semantics = torch.nn.functional.one_hot(band, N_CLASSES).permute(2, 0, 1).float()
    return TerrainMap(heights, (0.0, 0.0), _RESOLUTION_M, semantics)


def probe_inputs() -> tuple[torch.Tensor, torch.Tensor]:
    """x0 (K, 12) near the map's centre at a walking pace, and controls (K, H, 2) that
    sweep throttle and steer over [-1, 1]; deterministic."""
    x0 = torch.zeros(PROBE_K, STATE_DIM)
    x0[:, X] = 1.6 + 0.2 * torch.arange(PROBE_K)
    x0[:, Y] = 2.0
    x0[:, YAW] = torch.linspace(-0.5, 0.5, PROBE_K)
    x0[:, VX] = 0.5
    t = torch.linspace(-1.0, 1.0, PROBE_K * PROBE_H * CONTROL_DIM)
    controls = t.view(PROBE_K, PROBE_H, CONTROL_DIM).clone()
    controls[..., 0] = controls[..., 0].abs()  # forward, so the probe stays on the map
    return x0, controls


def probe_rollout(model, spec: str) -> None:
    """Roll ``model`` out once on the probe map and check the protocol.

    Args:
        model: a built model (with ``name``; ``reads_terrain`` chooses a map with or without
            the semantic layer).
        spec: how the user named it, for the message.

    Raises:
        ConfigError: the rollout raised, or returned something other than a float32
            (K, H + 1, 12) tensor of finite values with ``states[:, 0] == x0``, or
            changed its inputs in place.
    """
    reads = getattr(model, "reads_terrain", False)
    what = f"model {spec!r} ({model.name})"
    call = f"rollout(x0 ({PROBE_K}, {STATE_DIM}), controls ({PROBE_K}, {PROBE_H}, {CONTROL_DIM}))"
    terrain = probe_terrain(semantic=bool(reads))
    x0, controls = probe_inputs()
    x0_in, controls_in = x0.clone(), controls.clone()
    try:
        with torch.inference_mode():  # as MPPI and counterfactual replay call it
            states = model.rollout(x0_in, controls_in, terrain)
    except Exception as exc:  # noqa: BLE001 - user code: any failure breaks the protocol
        text = str(exc).strip().splitlines()
        hint = (
            "; if it reads the terrain classes (terrain.semantics), declare reads_terrain = True"
            if not reads
            else ""
        )
        raise ConfigError(
            f"{what}: {call} raised {type(exc).__name__}: "
            f"{text[0][:200] if text else '(no message)'}{hint}; {_HINT}"
        ) from exc
    want = (PROBE_K, PROBE_H + 1, STATE_DIM)
    if not isinstance(states, torch.Tensor):
        problem = f"returned a {type(states).__name__}, not a torch.Tensor"
    elif tuple(states.shape) != want:
        problem = f"returned shape {tuple(states.shape)}, expected (K, H + 1, 12) = {want}"
    elif states.dtype != torch.float32:
        problem = f"returned dtype {states.dtype}, expected torch.float32 (the dtype of x0)"
    elif not torch.isfinite(states).all():
        bad = int((~torch.isfinite(states)).sum())
        problem = f"returned {bad} non-finite values (NaN or inf) of {states.numel()}"
    elif not torch.equal(states[:, 0], x0):
        err = float((states[:, 0] - x0).abs().max())
        problem = f"did not return x0 as states[:, 0] (off by up to {err:.3g})"
    elif not (torch.equal(x0_in, x0) and torch.equal(controls_in, controls)):
        problem = "changed x0 or controls in place (MPPI reuses the controls after the rollout)"
    else:
        return
    raise ConfigError(f"{what}: {call} {problem}; {_HINT}")
