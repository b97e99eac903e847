"""The entropy term of the policy prior's loss, by name (``--learner.entropy``).

Each is computed from one draw of the tanh-squashed Gaussian prior: ``scaled`` is TD-MPC2's
``scaled_entropy``, ``authors`` the TAWM authors' code (``common/math.py``), ``plain`` −log π.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from tawm_models.layers import LOG_2PI


def entropy_plain(info: dict) -> torch.Tensor:
    """−log π(a|z) of the squashed sample."""
    return -info["log_prob"]


def entropy_scaled(info: dict) -> torch.Tensor:
    """TD-MPC2's scaled_entropy: −log_prob · A·g / (log_prob + 1e-8), g the pre-tanh log-prob."""
    a_dim = info["residual"].new_tensor(float(info["action_dim"]))
    gauss = info["residual"] - 0.5 * LOG_2PI * a_dim
    return -info["log_prob"] * (a_dim * gauss) / (info["log_prob"] + 1e-8)


def entropy_authors(info: dict) -> torch.Tensor:
    """The TAWM authors' −(A·(residual − ½ log 2π) − log_det_tanh)."""
    return -(info["action_dim"] * (info["residual"] - 0.5 * LOG_2PI) - info["log_det_tanh"])


ENTROPY: dict[str, Callable[[dict], torch.Tensor]] = {
    "scaled": entropy_scaled, "authors": entropy_authors, "plain": entropy_plain}
