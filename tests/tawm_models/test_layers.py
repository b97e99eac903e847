"""TD-MPC2's building blocks: each equals its reference definition, values and gradients."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tawm_models.activations import mish, simnorm, symexp, symlog
from tawm_models.layers import EnsembleMLP, TwoHot, dropout
from tests.tawm_models.wm_helpers import one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")


def test_symlog_inverts():
    x = torch.linspace(-1e3, 1e3, 1001, dtype=torch.float64)
    assert torch.allclose(symexp(symlog(x)), x, rtol=1e-12, atol=1e-9)


def test_simnorm_is_groupwise_softmax_with_its_gradient():
    torch.manual_seed(0)
    x = torch.randn(5, 3, 24, dtype=torch.float64, requires_grad=True)
    ref = torch.softmax(x.unflatten(-1, (3, 8)), -1).flatten(-2)
    assert torch.allclose(simnorm(x, 8), ref, atol=1e-12)
    assert torch.allclose(simnorm(x, 8).unflatten(-1, (3, 8)).sum(-1), torch.ones(5, 3, 3, dtype=torch.float64))
    assert torch.autograd.gradcheck(lambda t: simnorm(t, 8), (x,))
    # Groups far apart: each must still be its own softmax (a row-wide shift made the low group uniform).
    big = torch.tensor([[1e4, -1e4, 0, 0, 0, 0, 0, 0, 10, 0, 0, 0, 0, 0, 0, 0]])
    ref = torch.softmax(big.unflatten(-1, (2, 8)), -1).flatten(-2)
    out = simnorm(big, 8)
    assert torch.allclose(out, ref, atol=1e-7)
    assert out[0, 8] > 0.999


# Multiples of 1/8 up to ±1e4: differences within a group are exact in float32, so only exp, sums and products round.
_logits = st.one_of(st.integers(-128, 128), st.integers(-80_000, 80_000)).map(lambda k: k / 8)
_FAR_APART = [1e4, -1e4] + 6 * [0.0] + [10.0] + 15 * [0.0]


@settings(max_examples=300, deadline=None)
@given(st.lists(_logits, min_size=24, max_size=24), st.lists(st.floats(-4, 4, width=32), min_size=24, max_size=24))
# Far-apart groups, where torch's own float32 softmax gradient is 1.3e-6 from simnorm's.
@example(_FAR_APART, [-4.0 if i == 8 else 1.7 for i in range(24)])
def test_simnorm_float32_gradient_is_softmax_gradient_to_rounding(xs, ws):
    x = torch.tensor([xs], requires_grad=True)
    w = torch.tensor([ws])
    (simnorm(x, 8) * w).sum().backward()
    y = torch.softmax(x.detach().double().unflatten(-1, (3, 8)), -1)
    wd = w.double().unflatten(-1, (3, 8))
    exact = (y * (wd - (y * wd).sum(-1, keepdim=True))).flatten(-2)
    # y·w − y·Σy·w cancels, so float32 errs relative to those terms: ≤ 16·eps to first order (+tiny: subnormals).
    scale = (y * (wd.abs() + (y * wd.abs()).sum(-1, keepdim=True))).flatten(-2)
    f32 = torch.finfo(torch.float32)
    assert ((x.grad.double() - exact).abs() <= 16 * f32.eps * scale + f32.tiny).all()


def test_mish_matches_torch_and_its_gradient():
    x = (torch.randn(2000, dtype=torch.float64) * 6).requires_grad_()
    assert torch.allclose(mish(x), F.mish(x), atol=1e-12)
    assert torch.autograd.gradcheck(mish, (x[:50].detach().requires_grad_(),))
    extreme = torch.tensor([-1e4, -100.0, 0.0, 100.0, 1e4])
    assert torch.allclose(mish(extreme), F.mish(extreme))


def test_dropout_is_bernoulli_with_inverted_scaling():
    torch.manual_seed(0)
    x = torch.ones(400, 1000)
    y = dropout(x, 0.01)
    dropped = (y == 0).float().mean().item()
    assert abs(dropped - 0.01) < 5 * (0.01 * 0.99 / x.numel()) ** 0.5  # within 5 sigma
    assert torch.allclose(y[y != 0], torch.full_like(y[y != 0], 1 / 0.99))
    assert dropout(x, 0.01, training=False) is x
    torch.manual_seed(1)
    a = dropout(x, 0.3)
    torch.manual_seed(1)
    assert torch.equal(a, dropout(x, 0.3))  # seeded


def test_two_hot_encodes_decodes_and_cross_entropy_matches_dense_form():
    th = TwoHot(101, -10, 10)
    target = torch.tensor([[-20.0], [-3.3], [0.0], [0.7], [5.0], [1e6]])
    enc = th.encode(target)
    assert torch.allclose(enc.sum(-1), torch.ones(6))
    assert (enc > 0).sum(-1).le(2).all()
    logits = torch.log(enc.clamp_min(1e-30))  # a distribution that is exactly the encoding
    clipped = symexp(symlog(target).clamp(-10, 10))
    assert torch.allclose(th.decode(logits), clipped, rtol=1e-4, atol=1e-5)
    logits = torch.randn(6, 101)
    dense = -(enc * torch.log_softmax(logits, -1)).sum(-1, keepdim=True)
    assert torch.allclose(th.cross_entropy(logits, target), dense, atol=1e-5)


def test_ensemble_heads_are_independent_normed_mlps():
    torch.manual_seed(0)
    ens = EnsembleMLP(3, 7, [16, 16], 5)
    for p in ens.parameters():
        torch.nn.init.normal_(p)
    x = torch.randn(4, 6, 7)
    out = ens(x)
    assert out.shape == (3, 4, 6, 5)
    for h in range(3):
        y = x
        for i in range(2):
            y = F.linear(y, ens.weights[i][h].T, ens.biases[i][h, 0])
            y = F.mish(F.layer_norm(y, (16,), ens.ln_weights[i][h, 0], ens.ln_biases[i][h, 0]))
        y = F.linear(y, ens.weights[2][h].T, ens.biases[2][h, 0])
        assert torch.allclose(out[h], y, atol=1e-5)
    assert torch.allclose(ens(x, heads=torch.tensor([2, 0])), out[[2, 0]], atol=1e-6)


def test_ensemble_detach_gives_no_parameter_gradient():
    ens = EnsembleMLP(2, 3, [8], 2)
    x = torch.randn(5, 3, requires_grad=True)
    ens(x, detach=True).sum().backward()
    assert x.grad is not None and all(p.grad is None for p in ens.parameters())


@pytest.mark.parametrize("p", [0.0, 0.5])
def test_ensemble_dropout_only_in_training(p):
    ens = EnsembleMLP(2, 3, [8], 2, dropout=p)
    x = torch.randn(5, 3)
    ens.eval()
    assert torch.equal(ens(x), ens(x))
