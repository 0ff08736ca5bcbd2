"""ADO's selection scores: pure functions of the competence map and terrain responsibilities.

- reactive: ``J_i = alpha E_i + beta V_i + gamma C_i``
- proactive: ``J_i = sum_k P(k | xi_future) [alpha E_ik + beta V_ik + gamma C_i]``

and ``i* = argmin_i J_i`` (ties go to the cheaper model). Every array may carry
leading batch dimensions, which the offline parameter sweep uses to score many
(alpha, beta, gamma) at once.
"""

from __future__ import annotations

import numpy as np

from ado_gym.config import check_number


def check_weights(alpha, beta, gamma) -> tuple[float, float, float]:
    """(alpha, beta, gamma) as floats if each is a finite number >= 0.

    Raises:
        ConfigError: naming the weight.
    """
    return tuple(
        float(check_number(key, v, 0.0))
        for key, v in (("alpha", alpha), ("beta", beta), ("gamma", gamma))
    )  # type: ignore[return-value]


def reactive_scores(E, V, C, alpha, beta, gamma) -> np.ndarray:
    """E, V, C (..., n) -> J (..., n); alpha, beta, gamma broadcast against (..., 1)."""
    return (
        np.asarray(alpha)[..., None] * E
        + np.asarray(beta)[..., None] * V
        + np.asarray(gamma)[..., None] * C
    )


def proactive_scores(E_k, V_k, C, p_future, alpha, beta, gamma) -> np.ndarray:
    """E_k, V_k (..., n, K), C (..., n), p_future (..., K) -> J (..., n)."""
    p = np.asarray(p_future)[..., None, :]
    a = np.asarray(alpha)[..., None]
    b = np.asarray(beta)[..., None]
    g = np.asarray(gamma)[..., None]
    per_cluster = a[..., None] * E_k + b[..., None] * V_k  # (..., n, K)
    return (p * per_cluster).sum(-1) + g * C * np.asarray(p_future).sum(-1)[..., None]


def select(J, C) -> np.ndarray:
    """argmin over the last axis; exact ties resolved toward lower cost C."""
    J = np.asarray(J, dtype=np.float64)
    order = np.argsort(np.asarray(C), axis=-1, kind="stable")  # cheapest first
    ranked = np.take_along_axis(J, np.broadcast_to(order, J.shape), axis=-1)
    return np.take_along_axis(
        np.broadcast_to(order, J.shape), ranked.argmin(-1)[..., None], axis=-1
    )[..., 0]
