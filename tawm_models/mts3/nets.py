"""MTS3's learned pieces: encoders, decoder, control network, block transitions, process noise.

Shapes and activations follow the authors' code (ALRhub/MTS3): ReLU MLPs, softplus + 1e-4
variances, an elu+1 parametrised process noise.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from tawm_models.mts3.gaussian import Belief, block_operators

VAR_FLOOR = 1e-4  # the authors' floor under every softplus variance


def mlp(in_dim: int, hidden: tuple[int, ...]) -> tuple[nn.Sequential, int]:
    """ReLU hidden layers; returns the stack and the width of its output."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    return nn.Sequential(*layers), in_dim


class GaussianEncoder(nn.Module):
    """x -> (latent observation w, its variance σ): the worker's and the window encoders."""

    def __init__(self, in_dim: int, out_dim: int, hidden: tuple[int, ...], out_norm: bool = False) -> None:
        super().__init__()
        self.body, width = mlp(in_dim, hidden)
        self.mean, self.var = nn.Linear(width, out_dim), nn.Linear(width, out_dim)
        # out_norm: a LayerNorm keeps latent observations on one scale (the authors' "post" option)
        self.norm = nn.LayerNorm(out_dim) if out_norm else nn.Identity()

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.body(x)
        return self.norm(self.mean(h)), F.softplus(self.var(h)) + VAR_FLOOR


class SplitDecoder(nn.Module):
    """Latent belief -> N(observation): mean from the latent mean, variance from (σu, σl, σs)."""

    def __init__(self, m: int, out_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.mean_body, wm = mlp(2 * m, hidden)
        self.var_body, wv = mlp(3 * m, hidden)
        self.mean, self.var = nn.Linear(wm, out_dim), nn.Linear(wv, out_dim)

    def forward(self, b: Belief) -> tuple[torch.Tensor, torch.Tensor]:
        mean = self.mean(self.mean_body(b.mean))
        return mean, F.softplus(self.var(self.var_body(b.packed_cov()))) + VAR_FLOOR


class ControlNet(nn.Module):
    """b(a): the worker's nonlinear action term added to the state mean (authors: LayerNorm last)."""

    def __init__(self, action_dim: int, lsd: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        body, width = mlp(action_dim, hidden)
        self.net = nn.Sequential(body, nn.LayerNorm(width), nn.Linear(width, lsd))

    def forward(self, a: torch.Tensor) -> torch.Tensor:
        return self.net(a)


class BlockTransition(nn.Module):
    """A learned 2x2-block linear map [[M11, M12], [M21, M22]] between 2·m latents.

    Initialised as the authors' (W11 = W22 = 0, W12 = 0.2 I, W21 = -0.2 I); blocks are band ⊙ W, and
    ``identity`` adds I to the diagonal blocks (RKN's banded transition, for A and X).
    """

    def __init__(self, m: int, bandwidth: int = -1, identity: bool = False) -> None:
        super().__init__()
        eye = torch.eye(m)
        self.w11, self.w22 = nn.Parameter(torch.zeros(m, m)), nn.Parameter(torch.zeros(m, m))
        self.w12, self.w21 = nn.Parameter(0.2 * eye), nn.Parameter(-0.2 * eye)
        band = torch.ones(m, m)
        if bandwidth >= 0:
            band = torch.triu(torch.tril(band, bandwidth), -bandwidth)
        self.register_buffer("band", band, persistent=False)
        self.register_buffer("eye", eye if identity else torch.zeros(m, m), persistent=False)

    def operators(self) -> tuple[torch.Tensor, torch.Tensor]:
        band = self.band
        return block_operators(self.eye + band * self.w11, band * self.w12, band * self.w21,
                               self.eye + band * self.w22)


def elup1(x: torch.Tensor) -> torch.Tensor:
    """exp(x) for x < 0, x + 1 otherwise: a positive map with gradient 1 for large x."""
    return torch.where(x < 0.0, torch.exp(x.clamp(max=0.0)), x + 1.0)


class ProcessNoise(nn.Module):
    """Learned diagonal process noise (Q for the worker, S for the task); σs = 0."""

    def __init__(self, lsd: int, init: float) -> None:
        super().__init__()
        raw = math.log(init) if init < 1.0 else init - 1.0  # inverse of elu+1
        self.raw = nn.Parameter(torch.full((lsd,), raw))

    def forward(self) -> Belief:
        var = elup1(self.raw)
        m = var.shape[0] // 2
        return Belief(torch.zeros_like(var), var[:m], var[m:], torch.zeros_like(var[:m]))
