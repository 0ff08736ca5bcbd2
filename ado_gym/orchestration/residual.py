"""The paper's residual error of a model over a window of N steps.

``e = (1 - lam) / (1 - lam^N) * sum_{j=1..N} lam^(j-1) * (e_pos_j + e_rot_j)``

with ``e_pos_j`` the Euclidean position error (m) and ``e_rot_j`` the geodesic
rotation error (rad, the angle of R_pred^T R_true) at step j of an open-loop
prediction started from the true state at step 0. The normalisation makes
``e`` a weighted mean of the per-step errors (for ``lam = 1``: the plain mean).
"""

from __future__ import annotations

import torch


def rotation_matrices(rpy: torch.Tensor) -> torch.Tensor:
    """(..., 3) ZYX Euler angles (roll, pitch, yaw) -> (..., 3, 3) body -> world rotations."""
    r, p, y = rpy.unbind(-1)
    cr, sr, cp, sp, cy, sy = r.cos(), r.sin(), p.cos(), p.sin(), y.cos(), y.sin()
    row0 = torch.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1)
    row1 = torch.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1)
    row2 = torch.stack([-sp, cp * sr, cp * cr], -1)
    return torch.stack([row0, row1, row2], -2)


def pose_errors(pred: torch.Tensor, true: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Position (m) and geodesic rotation (rad) errors of states (..., 12) -> two (...)."""
    e_pos = torch.linalg.vector_norm(pred[..., :3] - true[..., :3], dim=-1)
    rel = rotation_matrices(pred[..., 3:6]).transpose(-1, -2) @ rotation_matrices(true[..., 3:6])
    trace = rel.diagonal(dim1=-2, dim2=-1).sum(-1)
    e_rot = torch.acos(((trace - 1) / 2).clamp(-1.0, 1.0))
    return e_pos, e_rot


def discount_weights(n: int, lam: float, dtype=torch.float32, device="cpu") -> torch.Tensor:
    """(n,) weights ``(1 - lam) / (1 - lam^n) * lam^(j-1)``, j = 1..n (sum to 1), on
    ``device`` (computed in float64 on the CPU)."""
    j = torch.arange(n, dtype=torch.float64, device="cpu")
    w = lam**j
    return (w / w.sum()).to(device, dtype)


def discounted_residual_error(pred: torch.Tensor, true: torch.Tensor, lam: float) -> torch.Tensor:
    """The paper's e for windows: pred, true (..., N + 1, 12) -> (...).

    Step 0 (the shared initial state) is excluded; steps 1..N are weighted.
    """
    e_pos, e_rot = pose_errors(pred[..., 1:, :], true[..., 1:, :])
    weights = discount_weights(pred.shape[-2] - 1, lam, pred.dtype, pred.device)
    return ((e_pos + e_rot) * weights).sum(-1)
