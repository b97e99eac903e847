"""Elementwise pieces of TD-MPC2's networks: symlog/symexp, SimNorm's grouped softmax, Mish.

Apart from :mod:`tawm_models.layers` so that :mod:`tawm_models.fused` and the layers both import them.
"""

from __future__ import annotations

import torch
from torch import nn


def symlog(x: torch.Tensor) -> torch.Tensor:
    """sign(x)·ln(1 + |x|): compresses large rewards and values (DreamerV3, TD-MPC2)."""
    return torch.sign(x) * torch.log1p(x.abs())


def symexp(x: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`symlog`."""
    return torch.sign(x) * torch.expm1(x.abs())


class _SimNormFn(torch.autograd.Function):
    """Softmax over groups, each shifted by its own max (torch's kernel is slow for groups of 8 on CPU)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, group: int) -> torch.Tensor:
        x3 = x.unflatten(-1, (x.shape[-1] // group, group))
        e3 = torch.exp(x3 - x3.amax(-1, keepdim=True))
        y = e3.div_(e3.sum(-1, keepdim=True)).flatten(-2)
        ctx.group = group
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        (y,) = ctx.saved_tensors
        shape = (y.shape[-1] // ctx.group, ctx.group)
        gy = (grad * y).unflatten(-1, shape)
        y3 = y.unflatten(-1, shape)
        return (gy - y3 * gy.sum(-1, keepdim=True)).flatten(-2), None


def simnorm(x: torch.Tensor, group: int) -> torch.Tensor:
    """Softmax over consecutive groups of ``group`` features: every group lies on a simplex."""
    return _SimNormFn.apply(x, group)


class SimNorm(nn.Module):
    """Simplicial normalisation of TD-MPC2's latent (groups of ``group``, default 8)."""

    def __init__(self, group: int = 8) -> None:
        super().__init__()
        self.group = group

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return simnorm(x, self.group)

    def extra_repr(self) -> str:
        return f"group={self.group}"


class _MishFn(torch.autograd.Function):
    """Mish(x) = x·tanh(softplus(x)) from vectorised passes (torch's CPU mish is not vectorised)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        t = torch.exp(x).log1p_().tanh_()
        ctx.save_for_backward(x, t)
        return x * t

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        # d/dx x·t(x) = t + x·sigmoid(x)·(1 - t²)
        x, t = ctx.saved_tensors
        d = torch.addcmul(torch.ones_like(t), t, t, value=-1.0)
        return d.mul_(torch.sigmoid(x)).mul_(x).add_(t).mul_(grad)


def mish(x: torch.Tensor) -> torch.Tensor:
    """Mish activation (Misra, 2019), equal to ``F.mish`` to float rounding."""
    return _MishFn.apply(x)
