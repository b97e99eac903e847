"""TD-MPC2's building blocks (Hansen et al., 2024): normed MLPs, SimNorm, an ensemble, two-hot."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from tawm_models.activations import mish, symexp, symlog
from tawm_models.fused import ln_mish


class Mish(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return mish(x)


def dropout(x: torch.Tensor, p: float, training: bool = True) -> torch.Tensor:
    """Inverted dropout drawn as Geometric(p) gaps between drops (F.dropout is ~4x slower at p = 0.01)."""
    if not training or p <= 0.0:
        return x
    n = x.numel()
    log_q = math.log1p(-p)
    m = int(n * p + 6.0 * math.sqrt(n * p) + 16)  # enough gaps to pass n but with ~1e-9 odds
    u = torch.rand(m, device=x.device).clamp_(min=1e-30)
    pos = torch.cumsum(torch.floor(torch.log(u) / log_q) + 1.0, 0, dtype=torch.float64) - 1.0
    while pos[-1] < n:  # practically never: draw more gaps
        u = torch.rand(m, device=x.device).clamp_(min=1e-30)
        more = torch.cumsum(torch.floor(torch.log(u) / log_q) + 1.0, 0, dtype=torch.float64) + pos[-1]
        pos = torch.cat([pos, more])
    mask = torch.full(x.shape, 1.0 / (1.0 - p), device=x.device, dtype=x.dtype)
    mask.view(-1)[pos[pos < n].long()] = 0.0
    return x * mask


class NormedLinear(nn.Linear):
    """``Linear -> Dropout (optional) -> LayerNorm -> activation``: TD-MPC2's hidden layer."""

    def __init__(self, in_features: int, out_features: int, dropout: float = 0.0,
                 act: nn.Module | None = None) -> None:
        super().__init__(in_features, out_features)
        self.ln = nn.LayerNorm(out_features)
        self.act = act if act is not None else Mish()
        self.dropout = dropout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.linear(x, self.weight, self.bias)
        if self.dropout and self.training:
            x = dropout(x, self.dropout)
        if isinstance(self.act, Mish):  # the common case, as one fused pass
            return ln_mish(x, self.ln.weight, self.ln.bias, self.ln.eps)
        return self.act(self.ln(x))


def mlp(in_dim: int, hidden: list[int], out_dim: int, out_act: nn.Module | None = None,
        dropout: float = 0.0) -> nn.Sequential:
    """Hidden NormedLinear layers (dropout on the first only), then a NormedLinear with
    ``out_act`` (e.g. SimNorm) or, without one, a plain Linear output layer."""
    dims = [in_dim, *hidden]
    layers: list[nn.Module] = [
        NormedLinear(dims[i], dims[i + 1], dropout=dropout if i == 0 else 0.0) for i in range(len(hidden))
    ]
    layers.append(NormedLinear(dims[-1], out_dim, act=out_act) if out_act is not None else nn.Linear(dims[-1], out_dim))
    return nn.Sequential(*layers)


class EnsembleMLP(nn.Module):
    """``n`` independent MLPs in :func:`mlp`'s layout, stacked: heads run as batched matmuls.

    ``forward(x, heads, detach)`` -> ``(len(heads), *x.shape[:-1], out_dim)``; ``detach`` uses the
    parameters without gradient (TD-MPC2's policy loss).
    """

    def __init__(self, n: int, in_dim: int, hidden: list[int], out_dim: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.n, self.dropout = n, dropout
        dims = [in_dim, *hidden, out_dim]
        self.weights = nn.ParameterList(nn.Parameter(torch.empty(n, dims[i], dims[i + 1])) for i in range(len(dims) - 1))
        self.biases = nn.ParameterList(nn.Parameter(torch.zeros(n, 1, dims[i + 1])) for i in range(len(dims) - 1))
        self.ln_weights = nn.ParameterList(nn.Parameter(torch.ones(n, 1, d)) for d in hidden)
        self.ln_biases = nn.ParameterList(nn.Parameter(torch.zeros(n, 1, d)) for d in hidden)
        for w in self.weights:
            nn.init.trunc_normal_(w, std=0.02)

    @property
    def out_weight(self) -> nn.Parameter:
        return self.weights[-1]

    def forward(self, x: torch.Tensor, heads: torch.Tensor | None = None, detach: bool = False) -> torch.Tensor:
        lead = x.shape[:-1]
        x = x.reshape(1, -1, x.shape[-1])
        n = self.n if heads is None else len(heads)

        def param(p: torch.Tensor) -> torch.Tensor:
            p = p if heads is None else p[heads]
            return p.detach() if detach else p

        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            # (1, M, K) broadcasts over the heads in the first layer: one batched matmul.
            x = torch.baddbmm(param(b), x.expand(n, -1, -1) if i == 0 else x, param(w))
            if i == last:
                break
            if i == 0 and self.dropout and self.training:
                x = dropout(x, self.dropout)
            x = ln_mish(x, param(self.ln_weights[i]), param(self.ln_biases[i]))
        return x.reshape(n, *lead, x.shape[-1])


def init_weights(module: nn.Module) -> None:
    """TD-MPC2's init: truncated normal (std 0.02) Linear weights, zero biases."""
    if isinstance(module, nn.Linear):
        nn.init.trunc_normal_(module.weight, std=0.02)
        if module.bias is not None:
            nn.init.zeros_(module.bias)


class TwoHot:
    """Two-hot classification of symlog scalars over ``num_bins`` bins on [vmin, vmax] (TD-MPC2's heads)."""

    def __init__(self, num_bins: int = 101, vmin: float = -10.0, vmax: float = 10.0) -> None:
        if num_bins < 2:
            raise ValueError("two-hot needs at least 2 bins")
        self.num_bins, self.vmin, self.vmax = num_bins, vmin, vmax
        self.bin_size = (vmax - vmin) / (num_bins - 1)
        self._bins: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}

    def bins(self, like: torch.Tensor) -> torch.Tensor:
        key = (like.device, like.dtype)
        if key not in self._bins:
            self._bins[key] = torch.linspace(self.vmin, self.vmax, self.num_bins, device=like.device, dtype=like.dtype)
        return self._bins[key]

    def _index(self, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        pos = (symlog(target).clamp(self.vmin, self.vmax) - self.vmin) / self.bin_size
        idx = pos.floor().clamp(max=self.num_bins - 2)  # the top value puts weight 1 on the last bin
        return idx.long(), pos - idx

    def encode(self, target: torch.Tensor) -> torch.Tensor:
        """(..., 1) scalars -> (..., num_bins) two-hot weights summing to 1."""
        idx, off = self._index(target)
        out = torch.zeros(*target.shape[:-1], self.num_bins, device=target.device, dtype=target.dtype)
        out.scatter_(-1, idx, 1.0 - off)
        return out.scatter_add_(-1, idx + 1, off)

    def decode(self, logits: torch.Tensor) -> torch.Tensor:
        """(..., num_bins) logits -> (..., 1) expected value, mapped back by symexp."""
        return symexp((torch.softmax(logits, dim=-1) @ self.bins(logits)).unsqueeze(-1))

    def cross_entropy(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Soft cross-entropy of logits against the two-hot encoding of (..., 1) ``target``, by gather."""
        logp = torch.log_softmax(logits, dim=-1)
        idx, off = self._index(target.expand(*logits.shape[:-1], 1))
        lo, hi = logp.gather(-1, idx), logp.gather(-1, idx + 1)
        return -(lo + off * (hi - lo))


def param_count(module: nn.Module) -> int:
    """Trainable parameters (TD-MPC2 counts these; target networks are excluded)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


LOG_2PI = math.log(2 * math.pi)
