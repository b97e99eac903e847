"""How a time-aware model uses Δt: the time map τ, the Δt input encoding, and the integrators.

Δt here is the control period of docs/design.md §1 (seconds), the time between two observations.
The paper's "Δt" is MuJoCo's timestep with an agent step of 10·Δt of physics; its training range
Log-Uniform(1 ms, 50 ms) is used here as a range of control periods (the issue's default).

Each option is a named entry of a small table so configs, checkpoints and docs share one name.
Equation numbers refer to the paper: Nhu, Son & Lin, "Time-Aware World Model for Adaptive Prediction
and Control" (arXiv:2506.08441).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

# --------------------------------------------------------------------------------------------
# τ(Δt): the integration "step" the latent moves by (paper §4.1.2, "State Transition").


def tau_ln(dt: torch.Tensor) -> torch.Tensor:
    """τ(Δt) = max(0, ln Δt + 5): the paper's text (§4.1.2, below Eq. 2's time-aware form).

    Zero for Δt ≤ e⁻⁵ s ≈ 6.74 ms: with this map the dynamics are frozen (z' = z) for every
    control period shorter than 6.74 ms, i.e. for a third of Log-Uniform(1, 50) ms. Kept as an
    option to reproduce the text; not the default.
    """
    return torch.clamp(torch.log(dt.clamp_min(1e-30)) + 5.0, min=0.0)


def tau_log10(dt: torch.Tensor) -> torch.Tensor:
    """τ(Δt) = (log10 Δt + 5)·[Δt > 0]: what the authors' code computes (the default).

    τ(0) = 0 exactly, so z' = z at Δt = 0 (the paper's motivating law, §4.1.2); τ(1 ms) = 2,
    τ(50 ms) ≈ 3.70. It is negative below 10 µs, a range no store here reaches (h ≥ 0.5 ms).
    """
    return torch.where(dt > 0, torch.log10(dt.clamp_min(1e-30)) + 5.0, torch.zeros_like(dt))


TAU_LINEAR_REF = 0.05
"""Δt at which the ``linear`` τ is 1: the top of the paper's training range, 50 ms."""


def tau_linear(dt: torch.Tensor) -> torch.Tensor:
    """τ(Δt) = Δt / 50 ms: Eq. 2 as the Euler step of an ODE, z' = z + d·Δt, in units of the
    training range's top (beyond the paper, whose τ is logarithmic).

    A step moves the latent in proportion to the time it covers, so 1 ms moves it 1/50 as far
    as 50 ms and z' → z as Δt → 0 at the rate physics does. With the log τs a 1 ms step moves
    it 54 % as far as a 50 ms one (τ = 2 vs 3.70), and d alone must learn to stand still.
    """
    return dt / TAU_LINEAR_REF


TAU: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"log10": tau_log10, "ln": tau_ln, "linear": tau_linear}

# --------------------------------------------------------------------------------------------
# The Δt feature appended to the inputs of d, reward, Q and policy (never the encoder).

_LOG_CENTER = 0.5 * (math.log(1e-3) + math.log(5e-2))
_LOG_HALF_RANGE = 0.5 * (math.log(5e-2) - math.log(1e-3))
DT_FLOOR = 1e-6
"""Δt below 1 µs (including 0) is encoded as 1 µs by the ``log`` input (log 0 is −∞)."""


def dt_input_raw(dt: torch.Tensor) -> torch.Tensor:
    """Δt in seconds, as the authors' code feeds it (values 0.001–0.05: ~50× smaller than the
    other inputs, so at TD-MPC2's init it moves the first pre-activation by ~1e-3)."""
    return dt


def dt_input_log(dt: torch.Tensor) -> torch.Tensor:
    """Normalised log Δt: (ln Δt − c)/s with [1 ms, 50 ms] ↦ [−1, 1] (fixed constants, so that
    models trained on other ranges read Δt the same way). The default: the feature has the
    scale of the other inputs and resolves 1 ms vs 2 ms as well as 25 ms vs 50 ms."""
    return (torch.log(dt.clamp_min(DT_FLOOR)) - _LOG_CENTER) / _LOG_HALF_RANGE


DT_INPUT: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"log": dt_input_log, "raw": dt_input_raw}

# --------------------------------------------------------------------------------------------
# Integrators. ``d(z, dt)`` is the network (action bound by the caller) evaluated on a batch;
# ``d_pair`` evaluates it at two Δt inputs on the same z in one call (for the paper's RK4).
# ``step(z, k, s)`` moves z along slope k by s: z + s·k, its renormalised form, or the
# multiplicative exp step (``world_model.LATENT_NORMS``, the SimNorm group size bound).
# ``tau`` is τ(Δt) broadcast to z, ``tau_half`` τ(Δt/2).

Step = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def euler(d, d_pair, z, dt, tau, tau_half, step: Step) -> torch.Tensor:
    """Eq. 2 with τ: z' = z + d(z, a, Δt)·τ(Δt) (§4.1.2). One network call."""
    return step(z, d(z, dt), tau)


def rk4(d, d_pair, z, dt, tau, tau_half, step: Step) -> torch.Tensor:
    """Textbook RK4 on dz/dτ = d(z, a, Δt) over a step of τ(Δt), Δt held as the conditioning
    input: k1 = d(z), k2 = d(z + k1·τ/2), k3 = d(z + k2·τ/2), k4 = d(z + k3·τ),
    z' = z + (k1 + 2k2 + 2k3 + k4)·τ/6. Four network calls."""
    half = 0.5 * tau
    k1 = d(z, dt)
    k2 = d(step(z, k1, half), dt)
    k3 = d(step(z, k2, half), dt)
    k4 = d(step(z, k3, tau), dt)
    return step(z, (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0, tau)


def rk4_paper(d, d_pair, z, dt, tau, tau_half, step: Step) -> torch.Tensor:
    """The paper's Eq. 4 (Appendix A) as written and as the authors' code runs it:

        k1 = d(z, Δt);    ẑ1 = z + d(z, Δt/2)·τ(Δt/2);   k2 = d(ẑ1, Δt)
        ẑ2 = z + d(ẑ1, Δt/2)·τ(Δt/2);                    k3 = d(ẑ2, Δt)
        ẑ3 = z + k3·τ(Δt);                               k4 = d(ẑ3, Δt)
        z' = z + (k1 + 2k2 + 2k3 + k4)·τ(Δt)/6

    The midpoints take *fresh* evaluations at Δt/2 (not k1, k2) and move by τ(Δt/2), which
    with a log τ is τ(Δt) − log10 2, almost a full step rather than half. Six network calls;
    the two on the same z (k1 with the Δt/2 call, k2 with the next) share one batched call.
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
