"""Open-loop windows at the model step from a dataset recorded at the control rate.

A window is N + 1 states ``dt`` apart (linearly interpolated between the 50 Hz
samples; yaw unwrapped first) and N controls, each the exact time average of
the piecewise-constant recorded commands over its model step. Both training
and evaluation use these windows, and so does counterfactual replay later.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.errors import ArtifactError
from ado_gym.orchestration.windowing import interpolate_windows


@dataclasses.dataclass
class Windows:
    """A batch of windows.

    Attributes:
        states: (M, N + 1, 12) float32. controls: (M, N, 2) float32.
        course: (M,) index into the dataset's courses. episode: (M,).
        majority_class: (M,) most frequent class under the chassis in the window.
        purity: (M,) share of the window's samples in that class.
    """

    states: torch.Tensor
    controls: torch.Tensor
    course: torch.Tensor
    episode: torch.Tensor
    majority_class: torch.Tensor
    purity: torch.Tensor

    def __len__(self) -> int:
        return self.states.shape[0]

    def subset(self, mask: torch.Tensor) -> Windows:
        return Windows(*(getattr(self, f.name)[mask] for f in dataclasses.fields(self)))


def _episode_windows(t, states, controls, classes, window: int, dt: float, stride: int):
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.02
    span = window * dt
    starts = np.arange(0, len(t), stride)
    starts = starts[t[starts] + span <= t[-1] + 1e-9]
    if len(starts) == 0:
        return None
    # the collector applies each command at the time of the state it was computed from
    interp, u = interpolate_windows(t, states, t, controls, t[starts], window, dt)
    # class statistics over the samples inside each window
    n_in = int(round(span / period))
    idx = np.minimum(starts[:, None] + np.arange(n_in), len(t) - 1)
    cls = classes[idx]
    counts = np.stack([(cls == k).sum(1) for k in range(5)], axis=1)
    return interp, u, counts.argmax(1), counts.max(1) / n_in, starts


def make_windows(
    data, window: int = 10, dt: float = 0.15, stride: int = 2, courses: list[int] | None = None
) -> Windows:
    """Windows from a loaded dataset (``dataset.load_dataset`` of ``ado-gym collect`` output).

    Args:
        window: N model steps. dt: model step, s. stride: control cycles between
            window starts. courses: restrict to these course indices.
    """
    out = {k: [] for k in ("states", "controls", "course", "episode", "majority_class", "purity")}
    episode = data["episode"]
    ep_course = data["episode_course"]
    # an episode restarted after a stranding is several segments; no window spans two
    segment = data["segment"] if "segment" in data else np.zeros(len(episode), np.int32)
    for e in range(len(ep_course)):
        if courses is not None and int(ep_course[e]) not in courses:
            continue
        in_episode = episode == e
        for g in np.unique(segment[in_episode]):
            sel = in_episode & (segment == g)
            res = _episode_windows(
                data["t"][sel].astype(np.float64),
                data["states"][sel],
                data["controls"][sel].astype(np.float64),
                data["classes"][sel],
                window,
                dt,
                stride,
            )
            if res is None:
                continue
            states, controls, majority, purity, _ = res
            out["states"].append(states)
            out["controls"].append(controls)
            out["course"].append(np.full(len(states), ep_course[e]))
            out["episode"].append(np.full(len(states), e))
            out["majority_class"].append(majority)
            out["purity"].append(purity)
    if not out["states"]:
        raise ArtifactError(
            f"no episode of the dataset is long enough for windows of {window} "
            f"x {dt} s; collect longer episodes (`ado-gym collect --seconds`)"
        )
    cat = {k: np.concatenate(v) for k, v in out.items()}
    return Windows(
        states=torch.from_numpy(cat["states"]).float(),
        controls=torch.from_numpy(cat["controls"]).float().clamp(-1, 1),
        course=torch.from_numpy(cat["course"]).long(),
        episode=torch.from_numpy(cat["episode"]).long(),
        majority_class=torch.from_numpy(cat["majority_class"]).long(),
        purity=torch.from_numpy(cat["purity"]).float(),
    )


def course_maps(data, semantic: bool = True):
    """One ``TerrainMap`` per course of a loaded dataset."""

    return [
        TerrainMap.from_grids(
            data["course_heights"][c],
            data["course_labels"][c] if semantic else None,
            tuple(data["course_origin"][c].tolist()),
            float(data["course_resolution"][c]),
        )
        for c in range(len(data["course_names"]))
    ]
