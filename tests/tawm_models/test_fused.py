"""The fused LayerNorm+affine+Mish kernel equals the eager ops (values and gradients)."""

from __future__ import annotations

import json
import os

import pytest
import torch
import torch.nn.functional as F

import tawm_models.fused as fused
from tawm_models.fused import ln_mish

needs_kernel = pytest.mark.skipif(not fused.available(), reason="no C compiler: the eager path is used")


def _reference(x, w, b):
    if w.dim() == 1:
        return F.mish(F.layer_norm(x, x.shape[-1:], w, b))
    return F.mish(F.layer_norm(x, x.shape[-1:]) * w + b)


def _grads(fn, x, w, b, g):
    x, w, b = (t.detach().clone().requires_grad_() for t in (x, w, b))
    y = fn(x, w, b)
    y.backward(g)
    return y.detach(), x.grad, w.grad, b.grad


@needs_kernel
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("shape,wshape", [((3, 37, 48), (48,)), ((2, 50, 64), (2, 1, 64)), ((1, 1), (1,))])
def test_fused_matches_eager(threads, shape, wshape):
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        gen = torch.Generator().manual_seed(0)
        x = torch.randn(*shape, generator=gen) * 3
        w, b = torch.randn(*wshape, generator=gen) + 1, torch.randn(*wshape, generator=gen)
        g = torch.randn(*shape, generator=gen)
        with fused.use(True):
            assert fused.enabled()
            got_all = _grads(ln_mish, x, w, b, g)
        for got, want in zip(got_all, _grads(_reference, x, w, b, g), strict=True):
            assert torch.allclose(got, want, rtol=1e-4, atol=1e-5)
    finally:
        torch.set_num_threads(before)


def test_fallback_paths_match(monkeypatch):
    x, w, b = torch.randn(4, 6, 16), torch.rand(16) + 0.5, torch.randn(16)
    want = _reference(x, w, b)
    assert torch.allclose(ln_mish(x.transpose(0, 1).contiguous().transpose(0, 1), w, b), want, atol=1e-5)
    monkeypatch.setattr(fused, "_LIB", False)  # as without a compiler
    assert torch.allclose(ln_mish(x, w, b), want, atol=1e-5)
    assert torch.allclose(ln_mish(x.double(), w.double(), b.double()), want.double(), atol=1e-5)


def test_default_follows_the_measurement(monkeypatch, tmp_path):
    monkeypatch.delenv("TAWM_FUSED", raising=False)
    monkeypatch.setattr(fused, "_cache_dir", lambda: tmp_path)
    monkeypatch.setattr(fused, "_CHOICE", None)
    monkeypatch.setattr(fused, "_busy", lambda: False)  # an idle machine (the suite itself loads it)
    with torch.inference_mode():  # as when the planner makes the first call
        made = fused.choice()
    assert fused.enabled() == (made["fused"] and fused.available())
    if fused.available():
        assert made["fused"] == (made["fused_ms"] < made["eager_ms"])
        saved = json.loads(next(tmp_path.glob("*_choice_t*.json")).read_text())
        assert saved == made
        # a later process reads the machine's choice instead of measuring again
        (next(tmp_path.glob("*_choice_t*.json"))).write_text(json.dumps({**made, "fused": not made["fused"]}))
        monkeypatch.setattr(fused, "_CHOICE", None)
        assert fused.enabled() == (not made["fused"])
    monkeypatch.setenv("TAWM_FUSED", "1")
    assert fused.enabled() == fused.available()
    monkeypatch.setenv("TAWM_FUSED", "0")
    assert not fused.enabled()
    monkeypatch.setenv("TAWM_FUSED", "1")
    with fused.use(False):
        assert not fused.enabled()


@needs_kernel
def test_exp_covers_the_clamped_range():
    """Pre-activations far beyond the kernel's exp clamp (-87, 20) still match the eager ops."""
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(64, 256, generator=gen) * 3
    w, b = torch.randn(256, generator=gen) * 25, torch.randn(256, generator=gen) * 5  # u in about ±200
    g = torch.randn(64, 256, generator=gen)
    with fused.use(True):
        got_all = _grads(ln_mish, x, w, b, g)
    for got, want in zip(got_all, _grads(_reference, x, w, b, g), strict=True):
        assert torch.allclose(got, want, rtol=1e-4, atol=1e-5)


def test_decided_by_names_the_switch(monkeypatch):
    monkeypatch.delenv("TAWM_FUSED", raising=False)
    if not fused.available():
        assert fused.decided_by() == "no kernel"
        return
    assert fused.decided_by() == "measurement"
    monkeypatch.setenv("TAWM_FUSED", "0")
    assert fused.decided_by() == "TAWM_FUSED"
    with fused.use(True):
        assert fused.decided_by() == "use()"


@needs_kernel
def test_a_busy_machine_measures_nothing_and_keeps_nothing(monkeypatch, tmp_path):
    """Measured beside other work, a choice decided every later process's path (a 2-thread choice
    made beside the study kept the slower eager ops); busy, every process takes the kernel alike."""
    monkeypatch.delenv("TAWM_FUSED", raising=False)
    monkeypatch.setattr(fused, "_cache_dir", lambda: tmp_path)
    monkeypatch.setattr(fused, "_CHOICE", None)
    monkeypatch.setattr(fused.os, "getloadavg", lambda: (2.0 * (os.cpu_count() or 1), 0.0, 0.0))
    with monkeypatch.context() as m:
        m.setattr(fused, "_time_ms", lambda *a: pytest.fail("measured on a busy machine"))
        made = fused.choice()
        assert made["fused"] and made["busy"] and fused.enabled() and not list(tmp_path.glob("*_choice_t*.json"))
    monkeypatch.setattr(fused, "_CHOICE", None)
    monkeypatch.setattr(fused.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    made = fused.choice()
    assert "busy" not in made and len(list(tmp_path.glob("*_choice_t*.json"))) == 1
