"""Accuracy of the model library per terrain class: the paper's residual error on windows."""

from __future__ import annotations

import torch

from ado_gym.orchestration.residual import discounted_residual_error
from ado_gym.terrain.classes import CLASS_NAMES

#: A window counts for a class when at least this share of it lies on that class.
PURITY = 0.75
#: "Flat" windows: |roll| and |pitch| stay below this (rad) throughout.
FLAT_TILT = 0.08


@torch.no_grad()
def window_errors(model, windows, maps, lam: float) -> torch.Tensor:
    """(M,) discounted residual error of ``model`` on every window."""
    out = torch.empty(len(windows))
    for c in torch.unique(windows.course).tolist():
        sel = torch.nonzero(windows.course == c)[:, 0]
        for chunk in sel.split(4096):
            pred = model.rollout(windows.states[chunk, 0], windows.controls[chunk], maps[c])
            out[chunk] = discounted_residual_error(pred, windows.states[chunk], lam)
    return out


def accuracy_table(models, windows, maps, lam: float) -> dict:
    """Mean error per model and class (windows of >= PURITY one class) and over all windows.

    Returns:
        ``{"classes": {class: {"windows": n, model: e, ...}}, "all": {...}}``.
    """
    errors = {m.name: window_errors(m, windows, maps, lam) for m in models}
    table: dict = {"classes": {}, "all": {"windows": len(windows)}}
    for name, e in errors.items():
        table["all"][name] = round(float(e.mean()), 4)
    pure = windows.purity >= PURITY
    for k, cls in enumerate(CLASS_NAMES):
        sel = pure & (windows.majority_class == k)
        row = {"windows": int(sel.sum())}
        for name, e in errors.items():
            row[name] = round(float(e[sel].mean()), 4) if sel.any() else None
        table["classes"][cls] = row
    flat = (
        pure
        & (windows.majority_class == 0)
        & (windows.states[:, :, 3:5].abs().amax(dim=(1, 2)) < FLAT_TILT)
    )
    row = {"windows": int(flat.sum())}
    for name, e in errors.items():
        row[name] = round(float(e[flat].mean()), 4) if flat.any() else None
    table["classes"][f"concrete, flat (tilt < {FLAT_TILT} rad)"] = row
    return table


def format_accuracy(table: dict) -> str:
    """Markdown table: classes as rows, models as columns, plus M1 / M3."""
    models = [k for k in table["all"] if k != "windows"]
    head = "| terrain | windows | " + " | ".join(f"{m} e" for m in models) + " | M1 / M3 |"
    lines = [head, "|---|---:|" + "---:|" * (len(models) + 1)]
    rows = list(table["classes"].items()) + [("all held-out windows", table["all"])]
    for cls, row in rows:
        vals = " | ".join("" if row.get(m) is None else f"{row[m]:.3f}" for m in models)
        ratio = f"{row['M1'] / row['M3']:.2f}" if row.get("M1") and row.get("M3") else ""
        lines.append(f"| {cls} | {row['windows']} | {vals} | {ratio} |")
    return "\n".join(lines)


#: Stall foresight: a window is a *stall* when the throttle asks for motion (mean throttle
#: above ``STALL_THROTTLE``), the crawler starts it moving (forward speed above
#: ``GO_SPEED`` m/s) and ends it stopped (below ``STALL_SPEED`` m/s): the onset of bogging
#: down or hanging up, not a crawler already stuck. It is a *go* when the speed stays above
#: ``GO_SPEED`` at the end. A model foresees the stall when it predicts an end speed below
#: ``FORESEEN_SPEED`` m/s.
STALL_THROTTLE, STALL_SPEED, GO_SPEED, FORESEEN_SPEED = 0.3, 0.1, 0.4, 0.25


@torch.no_grad()
def stall_foresight(models, windows, maps) -> dict:
    """How often each model predicts the crawler bogging down or hanging up when it does.

    On open-loop windows (the true initial state, the executed controls): among *stall*
    windows, the share where the model's predicted forward speed at the window's end is
    below ``FORESEEN_SPEED`` (foreseen); among *go* windows the same share (false alarms).

    Returns:
        ``{"stall_windows": n, "go_windows": n, model: {"foreseen": f, "false_alarms": f}}``.
    """
    asks = (windows.controls[:, :, 0].mean(1) > STALL_THROTTLE) & (
        windows.states[:, 0, 6] > GO_SPEED
    )
    end_speed = windows.states[:, -1, 6]
    stall = asks & (end_speed < STALL_SPEED)
    go = asks & (end_speed > GO_SPEED)
    table: dict = {"stall_windows": int(stall.sum()), "go_windows": int(go.sum())}
    for model in models:
        predicted = torch.empty(len(windows))
        for c in torch.unique(windows.course).tolist():
            sel = torch.nonzero(windows.course == c)[:, 0]
            for chunk in sel.split(4096):
                pred = model.rollout(windows.states[chunk, 0], windows.controls[chunk], maps[c])
                predicted[chunk] = pred[:, -1, 6]
        low = predicted < FORESEEN_SPEED
        table[model.name] = {
            "foreseen": round(float(low[stall].float().mean()), 3) if stall.any() else None,
            "false_alarms": round(float(low[go].float().mean()), 3) if go.any() else None,
        }
    return table


def format_foresight(table: dict) -> str:
    """Markdown table of ``stall_foresight``: models as rows."""
    models = [k for k in table if k not in ("stall_windows", "go_windows")]
    lines = [
        f"| model | stalls foreseen ({table['stall_windows']} stall windows) "
        f"| false alarms ({table['go_windows']} go windows) |",
        "|---|---:|---:|",
    ]
    for m in models:
        row = table[m]
        cells = [
            "" if row[k] is None else f"{100 * row[k]:.0f}%" for k in ("foreseen", "false_alarms")
        ]
        lines.append(f"| {m} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)
