"""Step-by-step references the horizon-parallel and row-layout models are tested against."""

import math

import torch


def reference_bicycle(x0, controls, cfg):
    """The lagged kinematic bicycle at the chassis centre, one step at a time.

    Integrates each lag exactly over the step (``y' = (target - y) / tau``, target
    held), written out as the textbook recurrence rather than the matrix form.

    Returns:
        Per-step mean body velocities vx, vy (m/s), wz (rad/s): three (K, H).
    """
    vx0, vy0, wz0 = x0[:, 6], x0[:, 7], x0[:, 11]
    speed = torch.sign(vx0) * torch.sqrt(vx0**2 + vy0**2)
    kappa = wz0 * vx0 / (vx0**2 + 0.1**2)
    out = []
    for k in range(controls.shape[1]):
        means = []
        for value, target, tau in (
            (speed, controls[:, k, 0] * cfg.v_max, cfg.speed_lag),
            (kappa, torch.tan(controls[:, k, 1] * cfg.max_steer) / cfg.wheelbase, cfg.steer_lag),
        ):
            if tau == 0:  # no lag: the target at once
                means += [target, target]
                continue
            a = math.exp(-cfg.dt / tau)
            # mean of target + (value - target) exp(-t / tau) over [0, dt]
            means.append(target + (value - target) * tau / cfg.dt * (1 - a))
            means.append(target + (value - target) * a)  # value at dt
        v_mean, speed, k_mean, kappa = means
        beta = torch.atan(0.5 * cfg.wheelbase * k_mean)
        out.append(
            (v_mean * torch.cos(beta), v_mean * torch.sin(beta), v_mean * torch.cos(beta) * k_mean)
        )
    return tuple(torch.stack(parts, dim=1) for parts in zip(*out, strict=True))
