"""MTS3 options as the authors' code has them: the encoders' LayerNorm off by default, the task_imp curriculum."""

import pytest
import torch
from torch import nn

from tawm_models.mts3 import Mts3Config, Mts3Learner
from tests.tawm_models.test_mts3_model import SMALL, learner, random_batch

pytestmark = pytest.mark.usefixtures("one_thread")


def _norms(ln: Mts3Learner) -> list[nn.Module]:
    m = ln.model
    return [m.obs_encoder.norm, m.abs_obs_encoder.norm, m.abs_act_encoder.norm]


def test_encoder_layernorm_is_off_by_default_and_an_option():
    assert all(isinstance(n, nn.Identity) for n in _norms(learner()))
    with_norm = learner(encoder_out_norm=True)
    assert all(isinstance(n, nn.LayerNorm) for n in _norms(with_norm))
    x = torch.randn(7, 39) * 5 + 3
    w, _ = with_norm.model.obs_encoder(x)
    assert torch.allclose(w.mean(-1), torch.zeros(7), atol=1e-5)  # LayerNorm'd latent observations


def test_a_checkpoint_from_before_the_option_keeps_its_layernorm():
    old = learner(encoder_out_norm=True)
    old.update(random_batch(16, 4))
    state = old.state_dict()
    del state["config"]["encoder_out_norm"]  # as stored before the field existed
    clone = Mts3Learner.from_state_dict(state)
    assert clone.cfg.encoder_out_norm and all(isinstance(n, nn.LayerNorm) for n in _norms(clone))


def test_task_imp_curriculum_rises_from_005_by_01_to_075_as_the_authors():
    ln = learner(window_mask_every=5)
    rates = [ln.window_mask_rate(u) for u in range(0, 50, 5)]
    assert rates == pytest.approx([0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.75, 0.75])
    assert ln.window_mask_rate(4) == pytest.approx(0.05)
    assert learner(window_mask_every=0).window_mask_rate(0) == 0.75  # no curriculum
    assert Mts3Config().window_mask_start == 0.05 and Mts3Config().window_mask_max == 0.75


def test_the_curriculum_reaches_the_training_masks_and_follows_resumes():
    # window-shown fraction over many draws: at r the hidden share of windows 1.. averages r/2
    def hidden(ln: Mts3Learner) -> float:
        gen = torch.Generator().manual_seed(0)
        masks = torch.stack([ln.training_mask(4 * 16, 64, gen) for _ in range(200)])
        return 1.0 - float(masks[:, 4:].float().mean()) / (1 - ln.cfg.obs_mask_rate)

    ln = learner(window_mask_every=3)
    early = hidden(ln)
    ln.steps = 3 * 7  # the end of the ramp
    late = hidden(ln)
    assert early == pytest.approx(0.05 / 2, abs=0.01) and late == pytest.approx(0.75 / 2, abs=0.03)
    ln.update(random_batch(16, 4))
    assert Mts3Learner.from_state_dict(ln.state_dict()).window_mask_rate() == ln.window_mask_rate()


def test_validation_masks_do_not_move_with_the_curriculum():
    a, b = learner(), learner()
    b.steps = 1000
    batch = random_batch(16, 4, seed=2)
    assert a.evaluate(batch)["loss"] == b.evaluate(batch)["loss"]


def test_bad_curriculum_values_are_refused():
    with pytest.raises(ValueError, match="window_mask_start <= window_mask_max"):
        Mts3Config(**SMALL, window_mask_start=0.9)
    with pytest.raises(ValueError, match="window_mask_every must be >= 0"):
        Mts3Config(**SMALL, window_mask_every=-1)
