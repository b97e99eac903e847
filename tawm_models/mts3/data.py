"""What MTS3 needs from a tawm store: long exact sequences at one Δt, and the training split's
observation normalisation; a store without them is refused in one line.
"""

from __future__ import annotations

import numpy as np
import torch

from tawm_data.common.errors import UserError
from tawm_data.common.units import format_ms


def longest_sequence(ds, k: int, episodes: np.ndarray | None = None) -> int:
    """Steps of the longest exact sequence at Δt = k·h in ``episodes`` (0: not one transition)."""
    ok = ds.rem >= k
    if episodes is not None:
        ok &= np.isin(ds.episode_of_row, episodes)
    best = 0
    for r in range(min(k, len(ok))):
        sub = ok[r::k].astype(np.int8)
        if not sub.any():
            continue
        edges = np.diff(np.concatenate([[0], sub, [0]]))
        best = max(best, int((np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max()))
    return best


def check_sequences(ds, dt: float, steps: int, episodes: np.ndarray, what: str, window: int) -> int:
    """k of ``dt`` if ``episodes`` hold an exact ``steps``-step sequence there, else a one-line UserError."""
    k = ds.k_of(dt)
    if ds.sequence_mask(k, steps, episodes).any():
        return k
    longest = longest_sequence(ds, k, episodes)
    enough = [j for j in range(1, ds.max_k + 1) if longest_sequence(ds, j, episodes) >= steps]
    near = sorted(sorted(enough, key=lambda j: abs(np.log(j / k)))[:2])
    hint = f" ({' and '.join(format_ms(j * ds.physics_dt) for j in near)} have such sequences)" if near else ""
    raise UserError(
        f"{ds.path} has no exact sequence of {steps} steps (--mts3.window {window} x --mts3.sequence-windows "
        f"{steps // window}) at Δt = {format_ms(dt)} in its {what} episodes (longest: {longest} steps): lower "
        f"--mts3.sequence-windows or --mts3.window, or set --dt.fixed{hint}")


def obs_normalisation(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-dimension mean and std over every axis but the last (use the training split only)."""
    flat = obs.reshape(-1, obs.shape[-1]).double()
    return flat.mean(0).float(), flat.std(0, unbiased=False).float()


def training_normalisation(ds, k: int, episodes: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std of the training episodes' observations at period k·h (MTS3's inputs)."""
    rows = np.flatnonzero(np.isin(ds.episode_of_row, episodes))
    return obs_normalisation(torch.from_numpy(ds.obs_at(rows, np.full_like(rows, k))))
