"""Gaussian conditioning and marginalisation on MTS3's factorised beliefs (RKN, Becker et al. 2019).

A belief over a 2·m latent has covariance [[diag σu, diag σs], [diag σs, diag σl]]; every
operation maps such beliefs to such beliefs (docs/mts3.md).
"""

from __future__ import annotations

from typing import NamedTuple

import torch


class Belief(NamedTuple):
    """Gaussian over a 2·m latent: mean (..., 2m), covariance parts σu, σl, σs (..., m)."""

    mean: torch.Tensor
    cu: torch.Tensor
    cl: torch.Tensor
    cs: torch.Tensor

    def packed_cov(self) -> torch.Tensor:
        """(σu, σl, σs) side by side (..., 3m), the decoder's variance input."""
        return torch.cat([self.cu, self.cl, self.cs], dim=-1)

    def detach(self) -> Belief:
        return Belief(*(x.detach() for x in self))

    def __add__(self, other: Belief) -> Belief:  # sum of independent Gaussians
        return Belief(*(a + b for a, b in zip(self, other, strict=True)))


def stack(beliefs: list[Belief], dim: int = 0) -> Belief:
    return Belief(*(torch.stack(parts, dim=dim) for parts in zip(*beliefs, strict=True)))


def select(keep_first: torch.Tensor, first: Belief, second: Belief) -> Belief:
    """``first`` where ``keep_first`` (B,) is true, else ``second``."""
    k = keep_first[:, None]
    return Belief(*(torch.where(k, a, b) for a, b in zip(first, second, strict=True)))


def initial(batch: int, m: int, var: float, side: float, like: torch.Tensor) -> Belief:
    """Zero mean, σu = σl = ``var``, σs = ``side`` (the authors' fixed initial belief)."""
    full = like.new_full((batch, m), var)
    return Belief(like.new_zeros(batch, 2 * m), full, full.clone(), like.new_full((batch, m), side))


def diagonal(mean: torch.Tensor, var: torch.Tensor) -> Belief:
    """A belief with diagonal covariance (σs = 0) from a 2·m mean and 2·m variances."""
    m = mean.shape[-1] // 2
    return Belief(mean, var[..., :m], var[..., m:], torch.zeros_like(var[..., :m]))


def kalman_update(prior: Belief, w: torch.Tensor, var: torch.Tensor, valid: torch.Tensor) -> Belief:
    """Condition on a latent observation w ~ N(H z, diag var), H = [I 0] (RKN eqs. 2-7).

    ``valid`` (B,) bool: where false the prior is returned bit for bit.
    """
    m = w.shape[-1]
    denom = prior.cu + var
    q_u, q_l = prior.cu / denom, prior.cs / denom  # Kalman gain of the upper and lower halves
    residual = w - prior.mean[..., :m]
    mean = prior.mean + torch.cat([q_u * residual, q_l * residual], dim=-1)
    keep = 1.0 - q_u
    post = Belief(mean, keep * prior.cu, prior.cl - q_l * prior.cs, keep * prior.cs)
    return select(valid, post, prior)


def batch_update(prior: Belief, w: torch.Tensor, var: torch.Tensor, valid: torch.Tensor) -> Belief:
    """Condition on a set of latent observations at once (MTS3's batched task update).

w, var: (N, B, m); valid: (N, B). One Kalman update with the set's precision-weighted mean.
"""
    precision = torch.where(valid[..., None], 1.0 / var, torch.zeros_like(var))
    total = precision.sum(dim=0)
    any_valid = valid.any(dim=0)
    safe_total = torch.where(any_valid[:, None], total, torch.ones_like(total))
    w_bar = (precision * torch.where(valid[..., None], w, torch.zeros_like(w))).sum(dim=0) / safe_total
    return kalman_update(prior, w_bar, 1.0 / safe_total, any_valid)


def bayesian_aggregation(x: torch.Tensor, var: torch.Tensor, prior_var: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Posterior of a ~ N(0, prior_var) given x_t ~ N(a, var_t) (Volpp et al. 2021), (B, n)."""
    precision = 1.0 / var
    post_var = 1.0 / (1.0 / prior_var + precision.sum(dim=0))
    return post_var * (precision * x).sum(dim=0), post_var


def linear_transform(mats: tuple[torch.Tensor, torch.Tensor], b: Belief) -> Belief:
    """N(M z, M Σ Mᵀ) for a 2x2-block M, keeping the blocks' diagonals (RKN supplement eqs. 10-12).

    ``mats`` = (Mᵀ (2m, 2m), K (3m, 3m)) from :func:`block_operators`.
    """
    mean_t, cov_op = mats
    m = b.cu.shape[-1]
    cov = b.packed_cov() @ cov_op
    return Belief(b.mean @ mean_t, cov[..., :m], cov[..., m : 2 * m], cov[..., 2 * m :])


def block_operators(a11: torch.Tensor, a12: torch.Tensor, a21: torch.Tensor, a22: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor]:
    """The operators of :func:`linear_transform`, once per forward pass (two matmuls per predict)."""
    mean_t = torch.cat([torch.cat([a11, a12], 1), torch.cat([a21, a22], 1)], 0).T
    rows_u = torch.cat([a11 * a11, a12 * a12, 2.0 * a11 * a12], 1)
    rows_l = torch.cat([a21 * a21, a22 * a22, 2.0 * a21 * a22], 1)
    rows_s = torch.cat([a11 * a21, a12 * a22, a11 * a22 + a12 * a21], 1)
    return mean_t, torch.cat([rows_u, rows_l, rows_s], 0).T
