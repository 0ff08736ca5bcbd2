"""The figures of the evaluation commands.

``ado-gym compare``: bars of error and inference time, the error/latency scatter and
trajectories coloured by the active model (the paper's Fig. 3); ``ado-gym drive``: one
drive's picture; ``ado-gym sweep``: the Pareto plot (the paper's Fig. 4a); the
statistics of ``eval.stats``: performance profiles; ``train-selector --seeds``: the
learning curves over seeds.
"""

from __future__ import annotations

import os
import re

import numpy as np

from ado_gym.terrain.render import TopDownView, model_rgb, save_rgb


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
    """Two panels side by side: error e and inference ms/cycle per selector (one horizontal
    bar each, 95 % CI whiskers), sized to stay readable at 800 px for any number of rows."""
    plt = _plt()
    names = [short_label(r["selector"]) for r in rows]
    fig, axes = plt.subplots(1, 2, sharey=True, figsize=(8, 1.2 + 0.3 * len(rows)))
    y = np.arange(len(rows))
    for ax, key, title in (
        (axes[0], "error", "error e (m + rad)"),
        (axes[1], "inference_ms", "inference ms / cycle"),
    ):
        means = np.array([r[key] for r in rows], dtype=float)
        ci = np.nan_to_num(np.array([r[f"{key}_ci"] for r in rows], dtype=float))
        ax.barh(y, means, xerr=ci, capsize=3, color="#5a7fb8")
        ax.set_title(title, fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, names, fontsize=9)
    axes[0].invert_yaxis()  # first row on top, as in the table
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


def trajectories(labelled_paths: list[tuple], path: str, columns: int = 3) -> None:
    """A grid of top-down views, like Fig. 3: one per (label, course, xy (C+1, 2) world
    frame m, models (C,)), each path drawn on its own course (the one it drove)."""
    import cv2

    views: dict[int, TopDownView] = {}  # one per course object: a path shares its course's
    tiles = []
    for label, course, xy, models in labelled_paths:
        if id(course) not in views:  # 30 px/m: 240 px tiles, a grid of 15 stays < 0.5 MB
            views[id(course)] = TopDownView(course, px_per_m=30)
        view = views[id(course)]
        img = view.course_image()
        view.draw_models(img, xy, models, thickness=3)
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


def drive_picture(course, records, px_per_m: float = 60.0) -> np.ndarray:
    """Course image with each record's path (``xy``, ``models``) coloured by model."""
    view = TopDownView(course, px_per_m=px_per_m)
    img = view.course_image()
    for r in records:
        view.draw_models(img, r.xy, r.models, thickness=3)
    return img


#: Front colours per mode; models keep their colours of the paths (M1 green ...).
MODE_COLOURS = {"reactive": "tab:orange", "proactive": "tab:purple"}


def plot_pareto(by_mode, operating: dict | None = None, max_points: int = 20000, seed: int = 0):
    """Fig. 4a: every configuration (subsampled), the fronts, M1..Mn, oracle, knees.

    Args:
        by_mode: {mode: ``eval.sweep.SweepResult``} (``eval.sweep.front.results_by_mode``).
        operating: the operating point (``eval.sweep.operating_point``) to mark.
        max_points: configurations drawn per mode (a random subset beyond it).
        seed: seed of that subset.

    Returns:
        a ``matplotlib.figure.Figure`` (Agg canvas; pyplot's state is not touched).
    """
    from matplotlib.figure import Figure

    rng = np.random.default_rng(seed)
    # the legend goes below the axes, so it hides no marker (M2 sits in the upper right)
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot()
    for mode, r in by_mode.items():
        colour = MODE_COLOURS.get(mode, "grey")
        shown = (
            np.arange(len(r))
            if len(r) <= max_points
            else rng.choice(len(r), max_points, replace=False)
        )
        ax.scatter(
            r.inference_ms[shown],
            r.error[shown],
            s=3,
            color=colour,
            alpha=0.08,
            linewidths=0,
            rasterized=True,
        )
        front = r.front()
        ax.step(
            r.inference_ms[front],
            r.error[front],
            where="post",
            color=colour,
            lw=1.6,
            label=f"{mode} ADO: Pareto front",
        )
        k = r.knee()
        ax.plot(
            r.inference_ms[k],
            r.error[k],
            "o",
            ms=10,
            mfc="none",
            mec=colour,
            mew=2,
            label=f"{mode} knee (\u03b1={r.alpha[k]:g}, \u03b2={r.beta[k]:g}, "
            f"\u03b3={r.gamma[k]:g})",
        )
    first = next(iter(by_mode.values()))
    for i, (name, ep) in enumerate(first.endpoints.items()):
        rgb = np.array(model_rgb(i)) / 255
        ax.plot(ep.inference_ms, ep.error, "s", ms=9, color=rgb, mec="black", label=f"{name} alone")
    ax.plot(
        first.oracle.inference_ms,
        first.oracle.error,
        "*",
        ms=14,
        color="gold",
        mec="black",
        label="oracle (hindsight)",
    )
    if operating is not None:
        ax.plot(
            operating["inference_ms"],
            operating["error"],
            "x",
            ms=12,
            color="black",
            mew=2,
            label=f"operating point ({operating['mode']})",
        )
    ax.set_xlabel("mean inference time per control cycle (ms)")
    ax.set_ylabel("mean prediction error e of the active model")
    ax.set_title(
        f"(\u03b1, \u03b2, \u03b3) sweep: {len(first):,} configurations, {first.steps} steps"
    )
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=8)
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    return fig


def performance_profiles(doc: dict, path: str) -> None:
    """One panel per metric of ``stats.statistics``'s ``doc``: the share of each selector's
    episodes better than tau against tau, with the 95 % bootstrap band (rliable's
    performance profile)."""
    from ado_gym.envs.episode_metrics import by_key

    plt = _plt()
    titles = {key: m.title for key, m in by_key().items()}
    metrics = [(k, h) for k, h in doc["metrics"] if doc["profiles"].get(k, {}).get("tau")]
    if not metrics:
        return
    cols = min(3, len(metrics))
    rows = -(-len(metrics) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.9 * rows), squeeze=False)
    for ax, (key, higher) in zip(axes.flat, metrics, strict=False):
        prof = doc["profiles"][key]
        tau = np.asarray(prof["tau"], float)
        for selector, curve in prof.items():
            if selector == "tau":
                continue
            (line,) = ax.plot(tau, curve["share"], label=short_label(selector))
            ax.fill_between(tau, curve["low"], curve["high"], color=line.get_color(), alpha=0.2)
        ax.set_title(titles.get(key, key), fontsize=10)
        ax.set_xlabel("tau")
        ax.set_ylabel(f"share of episodes {'>' if higher else '<'} tau", fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(metrics) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def switch_figure(progress, action, hazards, names, title: str, path: str) -> None:
    """The model driven (step line, one row per model) against the progress along the path
    (m), with each hazard's span shaded and named: how far ahead of an onset it switched."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 2.6))
    shade = {"bunker": "#e8c77a", "sand_flat": "#f3e2b5", "rock_garden": "#b9b9b9"}
    for h in hazards:
        ax.axvspan(h.s_start, h.s_end, color=shade.get(h.kind, "#dddddd"), alpha=0.6, lw=0)
        ax.text(
            (h.s_start + h.s_end) / 2,
            len(names) - 0.45,
            h.kind.replace("_", " "),
            ha="center",
            va="top",
            fontsize=7,
        )
    ax.step(progress, action, where="post", color="#333333", lw=1.2)
    for i in range(len(names)):  # the model's colour where it drove
        on = np.where(np.asarray(action) == i, 1.0, np.nan)
        rgb = np.asarray(model_rgb(i), dtype=float) / 255.0
        ax.scatter(progress, on * i, s=4, color=rgb, zorder=3)
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.5, len(names) - 0.3)
    ax.set_xlabel("progress along the path (m)")
    ax.set_title(title, fontsize=9)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def success_inference(points: list[dict], path: str) -> None:
    """The leaderboard's figure: success rate against inference per cycle, one point per
    row with its 95 % intervals (Wilson on success, Student-t on inference).

    ``points``: dicts with ``label``, ``success``, ``success_low``, ``success_high``,
    ``inference_ms`` and ``inference_ms_ci``.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.8))
    cmap = plt.get_cmap("tab20")
    for i, p in enumerate(points):
        y = p["success"]
        yerr = [[y - p["success_low"]], [p["success_high"] - y]]
        xerr = [[np.nan_to_num(p["inference_ms_ci"])]] * 2
        ax.errorbar(
            [p["inference_ms"]],
            [y],
            xerr=xerr,
            yerr=yerr,
            fmt="o",
            capsize=3,
            color=cmap(i % 20),
            label=p["label"],
        )
    ax.set_xlabel("inference time per cycle, ms")
    ax.set_ylabel("success rate on the test courses")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    _save(fig, path)
