"""``--policy checkpoint:PATH`` records with a trained model's policy prior."""

import numpy as np
import pytest

from tawm_data.common.errors import UserError
from tawm_data.storage.store import Store
from tests.conftest import TINY_SPLIT, record_store


@pytest.fixture(scope="module")
def tiny_run(tiny_store, tmp_path_factory):
    from tawm_models.config import LearnerConfig, ModelConfig, TrainConfig
    from tawm_models.train import train

    out = tmp_path_factory.mktemp("runs") / "tawm"
    train(TrainConfig(model="tawm", store=tiny_store, out=out, updates=4, batch_size=16, checkpoint_every=4,
                      val_batches=1, progress=False, threads=1, split_seed=1, **TINY_SPLIT,
                      arch=ModelConfig(enc_dim=32, mlp_dim=32, latent_dim=32, num_q=2), learner=LearnerConfig(horizon=1)))
    return out


def test_checkpoint_policy_records_and_is_named_in_meta(tiny_run, tmp_path):
    path = record_store(tmp_path / "c.zarr", episodes=2, length=0.1, policy=f"checkpoint:{tiny_run}")
    store = Store(path)
    assert list(store.meta("policy")) == ["checkpoint:tawm", "checkpoint:tawm"]
    acting = store.data("action")[store.data("hold") >= 0]
    assert np.isfinite(acting).all() and np.abs(acting).max() <= 1 and acting.std(axis=0).max() > 0


def test_missing_checkpoint_is_refused_before_writing(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        record_store(tmp_path / "c.zarr", episodes=1, length=0.1, policy=f"checkpoint:{tmp_path / 'none.pt'}")
    assert not (tmp_path / "c.zarr").exists()
