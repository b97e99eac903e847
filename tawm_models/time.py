"""How a time-aware model uses Δt: the time map τ, the Δt input encoding, and the integrators.

Δt is the control period (docs/design.md §1), in seconds. Equation numbers refer to Nhu, Son & Lin,
"Time-Aware World Model for Adaptive Prediction and Control" (arXiv:2506.08441).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

# τ(Δt): the step the latent moves by (paper §4.1.2).


def tau_ln(dt: torch.Tensor) -> torch.Tensor:
    """τ(Δt) = max(0, ln Δt + 5), the paper's text (§4.1.2): zero, so frozen dynamics, below 6.74 ms."""
    return torch.clamp(torch.log(dt.clamp_min(1e-30)) + 5.0, min=0.0)


def tau_log10(dt: torch.Tensor) -> torch.Tensor:
    """τ(Δt) = (log10 Δt + 5)·[Δt > 0], the authors' code: τ(0) = 0, τ(1 ms) = 2, τ(50 ms) ≈ 3.70."""
    return torch.where(dt > 0, torch.log10(dt.clamp_min(1e-30)) + 5.0, torch.zeros_like(dt))


TAU_LINEAR_REF = 0.05
"""Δt at which the ``linear`` τ is 1: the top of the paper's training range, 50 ms."""


def tau_linear(dt: torch.Tensor) -> torch.Tensor:
    """τ(Δt) = Δt / 50 ms: z' → z as Δt → 0, as an ODE step would (beyond the paper)."""
    return dt / TAU_LINEAR_REF


TAU: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"log10": tau_log10, "ln": tau_ln, "linear": tau_linear}

# The Δt feature of d, reward, Q and policy (never the encoder).

_LOG_CENTER = 0.5 * (math.log(1e-3) + math.log(5e-2))
_LOG_HALF_RANGE = 0.5 * (math.log(5e-2) - math.log(1e-3))
DT_FLOOR = 1e-6
"""The ``log`` input encodes Δt below 1 µs (including 0) as 1 µs."""


def dt_input_raw(dt: torch.Tensor) -> torch.Tensor:
    """Δt in seconds, as the authors' code feeds it (~50× smaller than the other inputs)."""
    return dt


def dt_input_log(dt: torch.Tensor) -> torch.Tensor:
    """Normalised log Δt: (ln Δt − c)/s, fixed constants mapping [1 ms, 50 ms] to [−1, 1]."""
    return (torch.log(dt.clamp_min(DT_FLOOR)) - _LOG_CENTER) / _LOG_HALF_RANGE


DT_INPUT: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"log": dt_input_log, "raw": dt_input_raw}

# Integrators. d(z, dt): the network on a batch; d_pair: d at two Δt on the same z in one call;
# step(z, k, s): z moved along slope k by s (world_model.LATENT_NORMS); tau, tau_half: τ(Δt), τ(Δt/2).

Step = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def euler(d, d_pair, z, dt, tau, tau_half, step: Step) -> torch.Tensor:
    """Eq. 2 with τ: z' = z + d(z, a, Δt)·τ(Δt). One network call."""
    return step(z, d(z, dt), tau)


def rk4(d, d_pair, z, dt, tau, tau_half, step: Step) -> torch.Tensor:
    """Textbook RK4 on dz/dτ = d(z, a, Δt) over a step of τ(Δt). Four network calls."""
    half = 0.5 * tau
    k1 = d(z, dt)
    k2 = d(step(z, k1, half), dt)
    k3 = d(step(z, k2, half), dt)
    k4 = d(step(z, k3, tau), dt)
    return step(z, (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0, tau)


def rk4_paper(d, d_pair, z, dt, tau, tau_half, step: Step) -> torch.Tensor:
    """The paper's Eq. 4 (Appendix A) as written and as the authors' code runs it.

Its midpoints take fresh evaluations at Δt/2 and move by τ(Δt/2). Six network calls, run as four.
"""
    k1, m1 = d_pair(z, dt, 0.5 * dt)
    z1 = step(z, m1, tau_half)
    k2, m2 = d_pair(z1, dt, 0.5 * dt)
    z2 = step(z, m2, tau_half)
    k3 = d(z2, dt)
    k4 = d(step(z, k3, tau), dt)
    return step(z, (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0, tau)


INTEGRATORS = {"euler": euler, "rk4": rk4, "rk4-paper": rk4_paper}
NETWORK_CALLS = {"euler": 1, "rk4": 4, "rk4-paper": 6}
"""Evaluations of d per dynamics step (rk4-paper's 6 run as 4 batched calls)."""
