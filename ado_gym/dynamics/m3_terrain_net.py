"""M3, the map-conditioned network: a terrain autoencoder's embedding + a dynamics net.

Terrain encoding (TAL-style): a convolutional encoder turns the semantic
elevation map (height relative to its 0.3 m surroundings, plus the class
channels) into an embedding grid at half the map resolution. It is trained
first as an autoencoder: the embedding at a cell must reconstruct the local
patch around it (``PatchDecoder``), so each embedding vector summarises its
neighbourhood.

Speed: the encoder is fully convolutional, so instead of encoding a rotated
patch per sample and per step (about 0.3 s per 2000 x 30 rollout on 2 cores),
the whole map is encoded once per map update and every query bilinearly
samples the embedding grid at ``SAMPLE_POINTS`` around the predicted pose.
M3 still reads terrain at every step of every sample: those points move and
turn with the vehicle.

Dynamics: per step, (state features, the sampled embeddings) -> an MLP ->
corrections to the bicycle's mean velocities over the step (vx, vy, wz) and to
the plane-fit z, roll, pitch at the new pose. Sequential over the horizon
(``dynamics.sequential``).
"""

from __future__ import annotations

import os
import weakref

import torch
import torch.nn.functional as F
from torch import nn

from ado_gym.config import DynamicsConfig
from ado_gym.dynamics.sequential import (
    N_STEP_FEATURES,
    FieldReader,
    linear_layers,
    point_key,
    sequential_rollout,
)
from ado_gym.dynamics.terrain_map import TerrainMap
from ado_gym.dynamics.weights import WEIGHTS_DIR, header_int, load_into, read_weights
from ado_gym.terrain.classes import N_CLASSES

M3_WEIGHTS = os.path.join(WEIGHTS_DIR, "m3_terrain.npz")
#: Body-frame (forward, left) points where the embedding is read, m: centre,
#: the four wheels, and the ground the vehicle reaches within one step at top speed.
SAMPLE_POINTS = (
    (0.0, 0.0),
    (0.16, 0.125),
    (0.16, -0.125),
    (-0.16, 0.125),
    (-0.16, -0.125),
    (0.35, 0.0),
)
#: Heights are fed relative to a Gaussian local mean of this sigma (m), in units of HEIGHT_SCALE.
LOCAL_MEAN_SIGMA = 0.3
HEIGHT_SCALE = 0.05
#: Side of the patch the autoencoder reconstructs, in map cells.
AE_PATCH = 12
#: Output scales of the z (m), roll and pitch (rad) corrections.
ATTITUDE_SCALE = (0.02, 0.05, 0.05)


def map_layers(terrain: TerrainMap) -> torch.Tensor:
    """(1 + N_CLASSES, ny, nx) encoder input: relative height and class channels."""
    if terrain.semantics is None or terrain.semantics.shape[0] != N_CLASSES:
        raise ValueError(
            f"M3 needs a TerrainMap with a {N_CLASSES}-class semantic layer, e.g. "
            "TerrainMap.from_course(course, semantic=True)"
        )
    sigma = LOCAL_MEAN_SIGMA / terrain.resolution
    radius = int(3 * sigma)
    t = torch.arange(-radius, radius + 1, dtype=torch.float32, device=terrain.device)
    kernel = torch.exp(-0.5 * (t / sigma) ** 2)
    kernel = kernel / kernel.sum()
    h = terrain.heights[None, None]
    padded = F.pad(h, (radius, radius, radius, radius), mode="replicate")
    mean = F.conv2d(F.conv2d(padded, kernel.view(1, 1, 1, -1)), kernel.view(1, 1, -1, 1))
    relative = (h - mean)[0] / HEIGHT_SCALE
    return torch.cat([relative, terrain.semantics], dim=0)


class TerrainEncoder(nn.Module):
    """(B, 1 + N_CLASSES, ny, nx) -> (B, embed, ceil(ny / 2), ceil(nx / 2)); cell i <- input 2i."""

    def __init__(self, embed: int = 8, width: int = 16) -> None:
        super().__init__()
        self.embed = embed
        self.net = nn.Sequential(
            nn.Conv2d(1 + N_CLASSES, width, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(width, embed, 3, padding=1),
        )

    def forward(self, layers: torch.Tensor) -> torch.Tensor:
        return self.net(layers)


class PatchDecoder(nn.Module):
    """Autoencoder head: (B, embed) -> (B, 1 + N_CLASSES, AE_PATCH, AE_PATCH)."""

    def __init__(self, embed: int = 8, hidden: int = 128) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(embed, hidden),
            nn.ReLU(),
            nn.Linear(hidden, (1 + N_CLASSES) * AE_PATCH * AE_PATCH),
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z).view(-1, 1 + N_CLASSES, AE_PATCH, AE_PATCH)


class DynamicsHead(nn.Module):
    """(K, 8 + P * embed) -> (K, 6): planar residual (3) and z/roll/pitch corrections (3).

    Input columns: the 8 step features, then the embeddings channel-major (column
    ``8 + c * P + p`` is channel c at SAMPLE_POINTS[p]), the order of M3's reads.
    """

    def __init__(self, embed: int = 8, hidden: int = 48) -> None:
        super().__init__()
        self.hidden = hidden
        self.net = nn.Sequential(
            nn.Linear(N_STEP_FEATURES + len(SAMPLE_POINTS) * embed, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 6),
        )

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(N, F) -> (N, 6); rollouts run the same layers in row layout (``sequential``)."""
        return self.net(features)


class TerrainNet(nn.Module):
    """M3."""

    name = "M3"
    #: Reads the terrain classes (the map's semantic layer) through its encoder.
    reads_terrain = True
    description = (
        "map-conditioned network: conv terrain encoder (once per map update), then "
        "per step a bilinear read of the embedding at 6 body points and a 56-48-48-6 "
        "MLP; sequential over the horizon"
    )

    def __init__(
        self, config: DynamicsConfig | None = None, embed: int = 8, hidden: int = 48
    ) -> None:
        super().__init__()
        self.config = config or DynamicsConfig()
        self.encoder = TerrainEncoder(embed)
        self.head = DynamicsHead(embed, hidden)
        self.embed = embed
        self.register_buffer("points", torch.tensor(SAMPLE_POINTS, dtype=torch.float32))
        self.register_buffer("attitude_scale", torch.tensor(ATTITUDE_SCALE))
        self._cache: tuple[weakref.ref, int, torch.Tensor] | None = None
        # ``points`` as Python floats (the key of their cached projections), read here and
        # at ``load``: reading a device buffer at every rollout would wait for the device
        self._point_key = point_key(self.points)

    @classmethod
    def load(cls, path: str = M3_WEIGHTS) -> TerrainNet:
        """The model with weights from ``path`` (default: the shipped ones)."""
        tensors, header = read_weights(path)
        model = cls(
            embed=header_int(header, "embed", path), hidden=header_int(header, "hidden", path)
        )
        load_into(model, tensors, path)
        model._point_key = point_key(model.points)
        model.header = header
        return model.eval()

    def embedding(self, terrain: TerrainMap) -> torch.Tensor:
        """(embed, ceil(ny / 2), ceil(nx / 2)) embedding grid of a map, cached per map version."""
        cache = self._cache
        if (
            cache is not None
            and cache[0]() is terrain
            and cache[1] == terrain.version
            and not torch.is_grad_enabled()
        ):
            return cache[2]
        emb = self.encoder(map_layers(terrain)[None])[0]
        if not torch.is_grad_enabled():
            self._cache = (weakref.ref(terrain), terrain.version, emb)
        return emb

    def terrain_reader(self, terrain: TerrainMap, emb: torch.Tensor) -> FieldReader:
        """Pose rows (K, 5) -> (embed * P, K) embedding rows at SAMPLE_POINTS.

        Row ``c * P + p`` is channel c at point p (``sequential.FieldReader``); the
        embedding grid has cells of twice the map's resolution over the map's origin.
        """
        return FieldReader(
            emb, terrain.origin, 2 * terrain.resolution, self.points, self._point_key
        )

    def rollout(
        self, x0: torch.Tensor, controls: torch.Tensor, terrain: TerrainMap
    ) -> torch.Tensor:
        """x0 (K, 12), controls (K, H, 2) -> states (K, H + 1, 12)."""
        return self.rollout_with_embedding(x0, controls, terrain, self.embedding(terrain))

    def rollout_with_embedding(
        self, x0: torch.Tensor, controls: torch.Tensor, terrain: TerrainMap, emb: torch.Tensor
    ) -> torch.Tensor:
        """``rollout`` with a precomputed ``embedding(terrain)`` (training reuses it)."""
        return sequential_rollout(
            x0,
            controls,
            terrain,
            self.config,
            linear_layers(self.head.net),
            self.terrain_reader(terrain, emb),
            self.attitude_scale[:, None],
        )
