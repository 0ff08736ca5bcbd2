"""``ado-gym train-models``: fit M2 and M3 on a collected dataset, write shipped weights.

Both models are trained the way they are used: open-loop rollouts over
windows of N model steps from the true initial state, with a discounted
per-step loss on pose and velocity (a smooth stand-in for the paper's
residual error, which the validation reports exactly). M3's terrain encoder is
first trained as an autoencoder on the training courses' maps (TAL-style),
then fine-tuned with its dynamics head at a tenth of the head's step size.

M2 is fitted on firm-ground windows only (``M2_CLASSES``): in the paper M2's
residual captures the vehicle's own velocity-dependent transients, while slip
and speed loss on loose or rough ground are what only M3 can express. Fitted
on every class, the terrain-blind residual learns the *average* terrain's slip
and under-predicts speed on concrete (held-out flat concrete e 0.117, against
0.054 for M1 and 0.058 fitted on firm ground).

The last layer of every residual head starts at zero, so both models start
out as the steady-state bicycle (``base.bicycle_motion`` without lags) and
only learn corrections.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from ado_gym.config import DynamicsConfig, ResidualConfig
from ado_gym.dynamics.library import load_library
from ado_gym.dynamics.m1_bicycle import BicycleSE3
from ado_gym.dynamics.m2_residual import M2_WEIGHTS, BicycleResidual
from ado_gym.dynamics.m3_terrain_net import (
    AE_PATCH,
    M3_WEIGHTS,
    PatchDecoder,
    TerrainNet,
    map_layers,
)
from ado_gym.dynamics.terrain_map import wrap_angle
from ado_gym.dynamics.weights import WEIGHTS_DIR, weights_bytes
from ado_gym.errors import ArtifactError
from ado_gym.io import check_install_target, install_folder
from ado_gym.orchestration.residual import discount_weights
from ado_gym.terrain.classes import CLASS_NAMES
from ado_gym.training.accuracy import PURITY, accuracy_table, stall_foresight
from ado_gym.training.dataset import load_dataset
from ado_gym.training.windows import Windows, course_maps, make_windows

METADATA = os.path.join(WEIGHTS_DIR, "metadata.json")
#: Where ``ado-gym train-models`` writes unless told otherwise (``--install``: the package).
DEFAULT_OUT = os.path.join("runs", "models")


def out_dir_for(out: str | None, install: bool = False) -> str:
    """The weights folder of ``ado-gym train-models``: ``--out``, else the package's
    shipped weights with ``--install``, else ``DEFAULT_OUT`` (never the package by default:
    it may be read-only, and its weights are what the README's results were made with)."""
    if out:
        return out
    return WEIGHTS_DIR if install else DEFAULT_OUT


def rollout_loss(pred: torch.Tensor, true: torch.Tensor, lam: float) -> torch.Tensor:
    """Discounted Huber loss on position (5 cm units), attitude (0.05 rad) and velocities."""
    w = discount_weights(pred.shape[1] - 1, lam)
    p, t = pred[:, 1:], true[:, 1:]
    pos = nn.functional.huber_loss(
        (p[..., :3] - t[..., :3]) / 0.05, torch.zeros_like(p[..., :3]), reduction="none"
    ).sum(-1)
    ang = wrap_angle(p[..., 3:6] - t[..., 3:6]) / 0.05
    rot = nn.functional.huber_loss(ang, torch.zeros_like(ang), reduction="none").sum(-1)
    dv = (p[..., [6, 7, 11]] - t[..., [6, 7, 11]]) / torch.tensor([0.2, 0.2, 0.3])
    vel = nn.functional.huber_loss(dv, torch.zeros_like(dv), reduction="none").sum(-1)
    return ((pos + rot + 0.3 * vel) * w).sum(-1).mean()


def _zero_last_layer(seq: nn.Sequential) -> None:
    last = [m for m in seq if isinstance(m, nn.Linear)][-1]
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)


class _CourseSampler:
    """Draws mini-batches of windows grouped by course (a rollout reads one map)."""

    def __init__(
        self, windows: Windows, gen: torch.Generator, courses_per_batch: int, per_course: int
    ) -> None:
        self.windows = windows
        self.gen = gen
        self.by_course = {
            int(c): torch.nonzero(windows.course == c)[:, 0] for c in torch.unique(windows.course)
        }
        self.keys = list(self.by_course)
        counts = torch.tensor([len(self.by_course[k]) for k in self.keys], dtype=torch.float)
        self.p = counts / counts.sum()
        self.courses_per_batch = min(courses_per_batch, len(self.keys))
        self.per_course = per_course

    def __call__(self):
        picks = torch.multinomial(
            self.p, self.courses_per_batch, replacement=False, generator=self.gen
        )
        for k in picks.tolist():
            idx = self.by_course[self.keys[k]]
            sel = idx[torch.randint(len(idx), (self.per_course,), generator=self.gen)]
            yield self.keys[k], self.windows.states[sel], self.windows.controls[sel]


def _fit(
    name: str, params, step_loss, sampler: _CourseSampler, iters: int, lr: float, progress: bool
) -> list[float]:
    """Adam with cosine decay; ``params`` is a list of tensors or of param groups."""

    opt = torch.optim.Adam(params, lr=lr)
    flat = [p for g in opt.param_groups for p in g["params"]]
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda i: 0.5 * (1 + math.cos(math.pi * min(i, iters) / iters)) * 0.95 + 0.05
    )
    losses = []
    bar = tqdm(range(iters), desc=f"train {name}", disable=not progress)
    for _ in bar:
        opt.zero_grad()
        total = sum(step_loss(course, x, u) for course, x, u in sampler())
        total.backward()
        nn.utils.clip_grad_norm_(flat, 5.0)
        opt.step()
        sched.step()
        losses.append(float(total.detach()))
        if len(losses) % 50 == 0:
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.3f}")
    return losses


#: Terrain classes M2 is fitted on: firm ground, wheel slip <= 1 % (``ado-gym terrain-physics``).
M2_CLASSES = ("concrete", "grass")


def firm_ground(windows: Windows) -> torch.Tensor:
    """(M,) bool: windows at least ``PURITY`` on one class of ``M2_CLASSES``."""

    ids = torch.tensor([CLASS_NAMES.index(c) for c in M2_CLASSES])
    return (windows.purity >= PURITY) & torch.isin(windows.majority_class, ids)


def train_m2(
    windows: Windows, maps, seed: int, iters: int, lam: float, progress: bool = True
) -> tuple[BicycleResidual, list[float]]:
    """M2 fitted on ``windows`` (the caller picks them: ``train_models`` passes firm ground)."""
    torch.manual_seed(seed)  # parameter init only; batches use the generator below
    model = BicycleResidual()
    _zero_last_layer(model.mlp.net)
    gen = torch.Generator().manual_seed(seed)
    sampler = _CourseSampler(windows, gen, courses_per_batch=4, per_course=64)

    def loss(course, x, u):
        return rollout_loss(model.rollout(x[:, 0], u, maps[course]), x, lam)

    losses = _fit("M2", list(model.parameters()), loss, sampler, iters, 3e-3, progress)
    return model.eval(), losses


def pretrain_autoencoder(
    model: TerrainNet, maps, seed: int, iters: int, progress: bool = True
) -> list[float]:
    """TAL-style: the embedding at a cell must reconstruct the AE_PATCH patch around it."""

    gen = torch.Generator().manual_seed(seed + 1)
    torch.manual_seed(seed + 1)
    decoder = PatchDecoder(model.embed)
    layers = [map_layers(m) for m in maps]
    params = list(model.encoder.parameters()) + list(decoder.parameters())
    opt = torch.optim.Adam(params, lr=2e-3)
    half = AE_PATCH // 2
    losses = []
    for _ in tqdm(range(iters), desc="train M3 terrain autoencoder", disable=not progress):
        opt.zero_grad()
        total = 0.0
        for c in torch.randint(len(layers), (4,), generator=gen).tolist():
            lay = layers[c]
            emb = model.encoder(lay[None])[0]  # (E, ny/2, nx/2)
            ny, nx = lay.shape[1:]
            # even cells line up with embedding cells exactly (stride 2)
            iy = 2 * torch.randint(half // 2 + 1, (ny - half) // 2 - 1, (64,), generator=gen)
            ix = 2 * torch.randint(half // 2 + 1, (nx - half) // 2 - 1, (64,), generator=gen)
            z = emb[:, iy // 2, ix // 2].T  # (64, E)
            offs = torch.arange(-half, half)
            rows = (iy[:, None] + offs)[:, :, None].expand(-1, -1, AE_PATCH)
            cols = (ix[:, None] + offs)[:, None, :].expand(-1, AE_PATCH, -1)
            target = lay[:, rows, cols].permute(1, 0, 2, 3)  # (64, C, S, S)
            total = total + nn.functional.mse_loss(decoder(z), target)
        total.backward()
        opt.step()
        losses.append(float(total.detach()) / 4)
    return losses


def train_m3(
    windows: Windows, maps, seed: int, iters: int, ae_iters: int, lam: float, progress: bool = True
) -> tuple[TerrainNet, list[float], list[float]]:
    torch.manual_seed(seed)
    model = TerrainNet()
    _zero_last_layer(model.head.net)
    train_courses = sorted(set(windows.course.tolist()))
    ae_losses = pretrain_autoencoder(
        model, [maps[c] for c in train_courses], seed, ae_iters, progress
    )
    layers = {c: map_layers(maps[c])[None] for c in train_courses}
    gen = torch.Generator().manual_seed(seed)
    sampler = _CourseSampler(windows, gen, courses_per_batch=4, per_course=64)

    def loss(course, x, u):
        # The pretrained encoder is fine-tuned with the head (at a tenth of its step size), so
        # the embedding keeps what matters for motion (bumpiness, softness), not only shape.
        emb = model.encoder(layers[course])[0]
        pred = model.rollout_with_embedding(x[:, 0], u, maps[course], emb)
        return rollout_loss(pred, x, lam)

    groups = [
        {"params": list(model.head.parameters())},
        {"params": list(model.encoder.parameters()), "lr": 2e-4},
    ]
    losses = _fit("M3", groups, loss, sampler, iters, 2e-3, progress)
    return model.eval(), ae_losses, losses


def split_courses(data) -> tuple[list[int], list[int]]:
    """Indices of training and held-out courses of a dataset."""
    split = [str(s) for s in data["course_split"]]
    return (
        [i for i, s in enumerate(split) if s == "train"],
        [i for i, s in enumerate(split) if s == "heldout"],
    )


def heldout_accuracy(data_path: str, weights_dir: str | None = None) -> dict:
    """``accuracy_table`` of the library (weights from ``weights_dir``, default the shipped
    ones) on the held-out courses of a dataset of ``ado-gym collect``, with the
    ``stall_foresight`` of each model on the same windows under ``"stall_foresight"``.

    Raises:
        ArtifactError: the dataset is unreadable (``dataset.load_dataset``) or has no
            held-out course.
    """
    rcfg = ResidualConfig()
    data = load_dataset(data_path)
    _, held = split_courses(data)
    if not held:
        raise ArtifactError(
            f"dataset {data_path} has no held-out course to evaluate on "
            "(see `ado-gym collect --help`)"
        )
    windows = make_windows(data, rcfg.window, DynamicsConfig().dt, stride=5, courses=held)
    library, maps = load_library(weights_dir), course_maps(data)
    table = accuracy_table(library, windows, maps, rcfg.lam)
    table["stall_foresight"] = stall_foresight(library, windows, maps)
    return table


#: Model steps of the open-loop windows M2 and M3 are trained on (3 s): longer than the
#: paper's 10-step error window, so a model learns how its errors compound over much of the
#: planner's 30-step horizon (a bowl of sand is crossed, and stalls at its far wall, within
#: about 3 s).
TRAIN_WINDOW = 20


def train_models(
    data_path: str,
    out_dir: str,
    seed: int = 0,
    iters: int = 2500,
    ae_iters: int = 800,
    m3_iters: int | None = 4000,
    command: str = "",
    progress: bool = True,
    train_window: int = TRAIN_WINDOW,
) -> dict:
    """Train M2 and M3 from ``data_path`` and write their weights and metadata to ``out_dir``.

    The three files are installed as one unit (``io.install_folder``): an interrupt leaves
    the old set or the new one. ``out_dir`` must be new, empty or an earlier weights folder
    (pass ``WEIGHTS_DIR`` to replace the shipped weights; ``load_library(out_dir)`` loads
    the others).

    Returns:
        The metadata written (command, seed, dataset summary, validation errors).
    """
    start = time.time()
    cfg, rcfg = DynamicsConfig(), ResidualConfig()
    names = [os.path.basename(p) for p in (M2_WEIGHTS, M3_WEIGHTS, METADATA)]
    check_install_target(out_dir, names)  # before training, not after
    data = load_dataset(data_path)
    train_c, held_c = split_courses(data)
    if not train_c or not held_c:
        raise ArtifactError(
            f"dataset {data_path} needs both training and held-out courses "
            "(see `ado-gym collect --help`)"
        )
    maps = course_maps(data)
    train_w = make_windows(data, train_window, cfg.dt, stride=2, courses=train_c)
    held_w = make_windows(data, rcfg.window, cfg.dt, stride=5, courses=held_c)
    m2_w = train_w.subset(firm_ground(train_w))
    if len(m2_w) == 0:
        raise ArtifactError(
            f"{data_path} has no training windows on {', '.join(M2_CLASSES)} "
            "to fit M2 on; collect on courses that include them"
        )
    m2, m2_losses = train_m2(m2_w, maps, seed, iters, rcfg.lam, progress)
    m3_iters = iters if m3_iters is None else m3_iters
    m3, ae_losses, m3_losses = train_m3(train_w, maps, seed, m3_iters, ae_iters, rcfg.lam, progress)
    table = accuracy_table([BicycleSE3(cfg), m2, m3], held_w, maps, rcfg.lam)
    meta = {
        "command": command,
        "seed": seed,
        "iters": {"M2": iters, "M3": m3_iters, "M3_autoencoder": ae_iters},
        "train_window": train_window,
        "dataset": json.loads(str(data["summary"])),
        "train_courses": [str(data["course_names"][c]) for c in train_c],
        "heldout_courses": [str(data["course_names"][c]) for c in held_c],
        "train_windows": len(train_w),
        "m2_train_windows": {"classes": list(M2_CLASSES), "windows": len(m2_w)},
        "heldout_windows": len(held_w),
        "final_loss": {
            "M2": float(np.mean(m2_losses[-50:])),
            "M3": float(np.mean(m3_losses[-50:])),
            "M3_autoencoder": float(np.mean(ae_losses[-50:])),
        },
        "heldout_error": table,
        "train_seconds": round(time.time() - start, 1),
    }
    provenance = {
        "command": command,
        "seed": seed,
        "dataset_samples": meta["dataset"].get("samples"),
    }
    install_folder(
        out_dir,
        {
            os.path.basename(M2_WEIGHTS): weights_bytes(
                m2.mlp, {"model": "M2", "hidden": m2.mlp.hidden, **provenance}
            ),
            os.path.basename(M3_WEIGHTS): weights_bytes(
                m3, {"model": "M3", "embed": m3.embed, "hidden": m3.head.hidden, **provenance}
            ),
            os.path.basename(METADATA): (json.dumps(meta, indent=2) + "\n").encode(),
        },
    )
    return meta
