"""τ maps, Δt encodings and integrators, against their definitions (paper Eq. 2, Eq. 4)."""

from __future__ import annotations

import math

import pytest
import torch

from tawm_models.time import INTEGRATORS, NETWORK_CALLS, dt_input_log, tau_linear, tau_ln, tau_log10
from tests.tawm_models.wm_helpers import one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")


def test_tau_maps():
    dt = torch.tensor([0.0, 1e-3, 6e-3, 7e-3, 0.05], dtype=torch.float64)
    assert tau_log10(dt).tolist() == [0.0, *[math.log10(v) + 5 for v in dt[1:].tolist()]]
    # ln: zero (frozen dynamics) below e^-5 s = 6.74 ms, as the docstring warns
    assert tau_ln(dt).tolist()[:3] == [0.0, 0.0, 0.0]
    assert tau_ln(dt)[3].item() == math.log(7e-3) + 5 > 0
    # linear: the time a step covers, in 50 ms units (zero at zero, 1 at the range's top)
    assert tau_linear(dt).tolist() == pytest.approx([0.0, 0.02, 0.12, 0.14, 1.0], rel=1e-12)


def test_log_dt_input_maps_the_paper_range_to_unit_interval():
    out = dt_input_log(torch.tensor([1e-3, 0.05, 0.0], dtype=torch.float64))
    assert torch.allclose(out[:2], torch.tensor([-1.0, 1.0], dtype=torch.float64))
    assert torch.isfinite(out[2])


def _plain(z, k, s):
    return z + s * k


def _counting(fn):
    calls = []

    def d(z, dt):
        calls.append(dt)
        return fn(z)

    def d_pair(z, t1, t2):
        calls.extend([t1, t2])
        return fn(z), fn(z)

    return d, d_pair, calls


def test_rk4_is_fourth_order_and_euler_first_order():
    # dz/dτ = -z: exact z(τ) = z0·e^{-τ}; RK4's one-step error is O(τ^5), Euler's O(τ^2)
    z0 = torch.ones(1, dtype=torch.float64)
    errors = {}
    for name in ("euler", "rk4"):
        for s in (0.1, 0.05):
            d, d_pair, _ = _counting(lambda z: -z)
            tau = torch.tensor([s], dtype=torch.float64)
            z1 = INTEGRATORS[name](d, d_pair, z0, tau, tau, tau, _plain)
            errors[name, s] = abs(z1.item() - math.exp(-s))
    assert 25 < errors["rk4", 0.1] / errors["rk4", 0.05] < 40  # ~2^5
    assert 3 < errors["euler", 0.1] / errors["euler", 0.05] < 5  # ~2^2


def test_rk4_paper_is_eq4_as_written():
    # d depends on its Δt input, so the fresh half-step evaluations are visible.
    def f(z, dt):
        return -z * (1 + dt)

    z = torch.tensor([0.7], dtype=torch.float64)
    dt = torch.tensor([0.02], dtype=torch.float64)
    tau, tau_h = tau_log10(dt), tau_log10(dt / 2)
    calls = []

    def d(x, t):
        calls.append(t)
        return f(x, t)

    def d_pair(x, t1, t2):
        calls.extend([t1, t2])
        return f(x, t1), f(x, t2)

    out = INTEGRATORS["rk4-paper"](d, d_pair, z, dt, tau, tau_h, _plain)
    k1 = f(z, dt)
    z1 = z + f(z, dt / 2) * tau_h
    k2 = f(z1, dt)
    z2 = z + f(z1, dt / 2) * tau_h
    k3 = f(z2, dt)
    k4 = f(z + k3 * tau, dt)
    assert torch.allclose(out, z + (k1 + 2 * k2 + 2 * k3 + k4) / 6 * tau, atol=1e-14)
    assert len(calls) == NETWORK_CALLS["rk4-paper"] == 6


def test_network_calls_per_step():
    for name, n in NETWORK_CALLS.items():
        d, d_pair, calls = _counting(lambda z: z)
        t = torch.ones(1)
        INTEGRATORS[name](d, d_pair, torch.ones(1), t, t, t, _plain)
        assert len(calls) == n
