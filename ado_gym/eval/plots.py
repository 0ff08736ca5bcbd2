"""Figures of ``ado-gym compare``: bars of error and inference time, error/latency scatter,
and trajectories coloured by the active model (the paper's Fig. 3)."""

from __future__ import annotations

import os
import re

import numpy as np

from ado_gym.eval.pictures import MODEL_RGB


def short_label(spec: str) -> str:
    """``ado-proactive:from=runs/x/sweep.json`` -> ``ado-proactive:from=sweep.json``."""
    return re.sub(r"(from|path)=([^,]+)", lambda m: f"{m[1]}={os.path.basename(m[2])}", spec)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> None:
    root, ext = os.path.splitext(path)
    tmp = f"{root}.tmp{ext}"
    fig.savefig(tmp, dpi=120)
    _plt().close(fig)
    os.replace(tmp, path)


def bar_chart(rows: list[dict], path: str) -> None:
    """Two panels: error e and inference ms/cycle per selector, 95 % CI whiskers."""
    plt = _plt()
    names = [short_label(r["selector"]) for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(max(6, 1.0 * len(rows) + 3), 3.6))
    for ax, key, title in (
        (axes[0], "error", "error e (m + rad)"),
        (axes[1], "inference_ms", "inference ms / cycle"),
    ):
        means = np.array([r[key] for r in rows], dtype=float)
        ci = np.nan_to_num(np.array([r[f"{key}_ci"] for r in rows], dtype=float))
        ax.bar(range(len(rows)), means, yerr=ci, capsize=3, color="#5a7fb8")
        ax.set_xticks(range(len(rows)), names, rotation=40, ha="right", fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def scatter(rows: list[dict], per_episode: dict[str, list[tuple[float, float]]], path: str) -> None:
    """Error e against inference time: one dot per episode, a cross per selector mean."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    cmap = plt.get_cmap("tab20")
    for i, r in enumerate(rows):
        pts = np.array(per_episode.get(r["selector"], []), dtype=float).reshape(-1, 2)
        c = cmap(i % 20)
        ax.scatter(pts[:, 1], pts[:, 0], s=14, color=c, alpha=0.5)
        ax.scatter(
            [r["inference_ms"]],
            [r["error"]],
            s=80,
            marker="X",
            color=c,
            edgecolor="k",
            label=short_label(r["selector"]),
        )
    ax.set_xlabel("inference time per cycle, ms")
    ax.set_ylabel("error e (m + rad)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    _save(fig, path)


def trajectories(
    course, labelled_paths: list[tuple[str, np.ndarray, np.ndarray]], path: str, columns: int = 3
) -> None:
    """A grid of top-down views, one per (label, xy (C+1, 2), models (C,)), like Fig. 3."""
    import cv2

    from ado_gym.terrain.render import TopDownView, save_rgb

    view = TopDownView(course, px_per_m=30)  # 240 px tiles: a grid of 15 stays < 0.5 MB
    tiles = []
    for label, xy, models in labelled_paths:
        img = view.course_image()
        if len(models):
            colours = np.array([MODEL_RGB[int(m) % len(MODEL_RGB)] for m in models])
            view.draw_segments(img, xy[: len(models) + 1], colours, thickness=3)
        for colour, width in (((0, 0, 0), 3), ((255, 255, 255), 1)):  # outlined text
            cv2.putText(
                img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, width, cv2.LINE_AA
            )
        tiles.append(img)
    if not tiles:
        return
    columns = min(columns, len(tiles))
    blank = np.full_like(tiles[0], 255)
    while len(tiles) % columns:
        tiles.append(blank)
    grid = np.vstack([np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)])
    save_rgb(path, grid)
