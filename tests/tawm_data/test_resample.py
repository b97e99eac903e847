"""Exact any-Δt resampling: transitions replay exactly, labels are Meta-World's, splits by episode."""

import mujoco
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tawm_data.common.errors import UserError
from tawm_data.recording import physics
from tawm_data.recording.evaluation import StateEvaluator
from tawm_data.recording.tasks import PAPER_TASKS, make_env, reset_to_layout
from tawm_data.resampling.resample import Dataset
from tawm_data.resampling.sampling import DtSampler, SequenceSampler
from tawm_data.storage.store import Store
from tests.conftest import record_store


@pytest.fixture(scope="module")
def ds(tiny_store):
    return Dataset.load(tiny_store)


def _naive_sequence_starts(ds, k, length):
    hold, ends = Store(ds.path).data("hold"), ds.ends
    out = []
    for i in range(len(hold)):
        e = ds.episode_of_row[i]
        ok = True
        for m in range(length):
            r = i + m * k
            if r + k > ends[e] - 1 or len(set(hold[r : r + k])) != 1 or hold[r] < 0:
                ok = False
                break
        if ok:
            out.append(i)
    return np.array(out)


@pytest.mark.parametrize(("k", "length"), [(1, 1), (3, 1), (5, 3), (20, 2), (40, 4)])
def test_sequence_starts_match_a_brute_force_scan(ds, k, length):
    assert np.array_equal(np.flatnonzero(ds.sequence_mask(k, length)), _naive_sequence_starts(ds, k, length))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_resampled_transitions_replay_exactly(tiny_store, data):
    ds = Dataset.load(tiny_store)
    store = Store(tiny_store)
    k = data.draw(st.sampled_from([1, 2, 5, 10, 25]))
    starts = np.flatnonzero(ds.sequence_mask(k))
    i = int(starts[data.draw(st.integers(0, len(starts) - 1))])
    e = int(ds.episode_of_row[i])
    env = make_env(ds.task)
    reset_to_layout(env, store.meta("rand_vec")[e], ds.physics_dt)
    states = store.root["data/sim_state"]
    physics.set_state(env, states[i])
    for _ in range(k):
        physics.physics_step(env, ds.action[i], ds.physics_dt)
    assert np.array_equal(physics.get_state(env), states[i + k])
    batch = ds.gather(np.array([i]), np.array([k]), horizon=1)
    obs, nxt = batch.obs[0, 0].numpy(), batch.obs[1, 0].numpy()
    assert np.array_equal(obs[:18], ds.frame[i]) and np.array_equal(nxt[:18], ds.frame[i + k])
    assert np.array_equal(nxt[18:36], ds.frame[i]), "the next observation's previous frame is Δt earlier"
    assert batch.dt.item() == pytest.approx(k * ds.physics_dt)


@pytest.mark.parametrize("task", PAPER_TASKS)
def test_precomputed_labels_equal_evaluate_state_of_the_derived_observation(tmp_path, task):
    """Rewards are labelled per row; at every Δt they must equal Meta-World's evaluate_state of
    the observation an agent at that Δt sees (whose previous frame depends on Δt)."""
    path = record_store(tmp_path / "s.zarr", task=task, episodes=2, length=0.3, policy="expert")
    ds, store = Dataset.load(path), Store(path)
    states = store.data("sim_state")
    rng = np.random.default_rng(0)
    for e in range(ds.n_episodes):
        env = make_env(task)
        reset_to_layout(env, store.meta("rand_vec")[e], ds.physics_dt)
        evaluate = StateEvaluator(env)
        for k in (1, 4, 25, 50):
            starts = np.flatnonzero(ds.sequence_mask(k, 1, np.array([e])))
            for i in rng.choice(starts, size=min(5, len(starts)), replace=False) if len(starts) else []:
                j = i + k
                prev = max(j - k, int(ds.starts[e]))
                obs = np.concatenate([_frame64(env, states[j]), _frame64(env, states[prev]), ds.goal[e]])
                reward, success = evaluate(states[j], obs, ds.action[i])
                assert np.float32(reward) == ds.reward[j] and success == ds.success[j], (k, i)


def _frame64(env, state):
    """Meta-World's float64 frame at a state (the store keeps float32 frames)."""
    physics.set_state(env, state)
    mujoco.mj_kinematics(env.model, env.data)
    return np.asarray(env._get_curr_obs_combined_no_goal(), dtype=np.float64)


def test_split_is_by_episode_disjoint_complete_and_seeded(ds):
    a, b = ds.split((0.5, 0.25, 0.25), seed=1), ds.split((0.5, 0.25, 0.25), seed=1)
    assert all(np.array_equal(x, y) for x, y in zip((a.train, a.val, a.test), (b.train, b.val, b.test), strict=True))
    ids = np.concatenate([a.train, a.val, a.test])
    assert sorted(ids) == list(range(ds.n_episodes)) and len(a.val) >= 1 and len(a.test) >= 1
    with pytest.raises(UserError, match="summing to 1"):
        ds.split((0.5, 0.5, 0.5))


def test_sampler_batches_are_seeded_shaped_and_exact(small_store):
    ds = Dataset.load(small_store)
    sp = ds.split(seed=0)
    make = lambda: SequenceSampler(ds, sp.train, 3, DtSampler.loguniform(0.001, 0.05), 64, seed=5)  # noqa: E731
    b1, b2 = make().sample(), make().sample()
    assert b1.obs.shape == (4, 64, 39) and b1.action.shape == (3, 64, 4) and b1.reward.shape == (3, 64)
    assert b1.obs.dtype == torch.float32 and b1.success.dtype == torch.bool
    assert torch.equal(b1.obs, b2.obs) and torch.equal(b1.dt, b2.dt)
    assert np.isin(b1.episode, sp.train).all()
    k = np.rint(b1.dt.numpy() / ds.physics_dt).astype(int)
    for s, kk in zip(b1.start, k, strict=True):
        assert ds.sequence_mask(kk, 3)[s]
    assert b1.dt.min() >= 0.001 - 1e-9 and b1.dt.max() <= 0.05 + 1e-9


def test_per_episode_dt_is_constant_within_an_episode(ds):
    s = SequenceSampler(ds, None, 1, DtSampler.loguniform(0.001, 0.02, per="episode"), 512, seed=0)
    b = s.sample()
    for e in np.unique(b.episode):
        assert len(np.unique(b.dt.numpy()[b.episode == e])) == 1


def test_choice_without_data_and_non_multiples_are_refused_with_nearest(ds):
    with pytest.raises(UserError, match="not a whole multiple.*use 1ms or 1.5ms"):
        SequenceSampler(ds, None, 1, DtSampler.fixed(0.0012), 8)
    with pytest.raises(UserError, match="nearest that work"):
        SequenceSampler(ds, None, 3, DtSampler.fixed(0.9), 8)
    assert ds.count(0.0005) == ds.frame.shape[0] - ds.n_episodes


def _fake_dataset(kinds: list[str]) -> Dataset:
    """A Dataset with only what ``split`` reads: one behaviour kind per episode."""
    fake = Dataset.__new__(Dataset)
    fake.policy, fake.starts, fake.path = np.asarray(kinds), np.arange(len(kinds)), "fake.zarr"
    return fake


@given(counts=st.lists(st.integers(3, 40), min_size=1, max_size=3), seed=st.integers(0, 10))
@settings(max_examples=40, deadline=None)
def test_stratified_split_puts_every_kind_in_every_split_in_proportion(counts, seed):
    kinds = [k for k, n in zip(("random", "medium", "expert"), counts, strict=False) for _ in range(n)]
    fake = _fake_dataset(kinds)
    sp = fake.split((0.75, 0.05, 0.2), seed=seed, every_kind=True)
    ids = np.concatenate([sp.train, sp.val, sp.test])
    assert sorted(ids) == list(range(len(kinds)))
    for kind, n in zip(("random", "medium", "expert"), counts, strict=False):
        of_kind = np.flatnonzero(fake.kinds() == kind)
        per_split = [np.isin(part, of_kind).sum() for part in (sp.train, sp.val, sp.test)]
        assert min(per_split) >= 1
        assert abs(per_split[2] - 0.2 * n) <= 1 and abs(per_split[1] - 0.05 * n) <= 1
    assert sp.test.tolist() == fake.split((0.75, 0.05, 0.2), seed=seed).test.tolist()  # seeded


def test_split_refuses_a_left_out_kind_and_a_small_validation_set():
    fake = _fake_dataset(["random"] * 2 + ["expert"] * 30)
    with pytest.raises(UserError, match="behaviour 'random' has 2 episode\\(s\\).*--episodes"):
        fake.split((0.75, 0.05, 0.2), every_kind=True)
    assert len(fake.split((0.75, 0.05, 0.2)).train) > 0  # without the check: random only in train
    with pytest.raises(UserError, match="validation split has 2 episode\\(s\\), fewer than 5"):
        fake.split((0.75, 0.05, 0.2), min_val=5)


def test_stratified_split_of_a_real_store_keeps_kinds_apart(small_store):
    ds = Dataset.load(small_store)
    sp = ds.split((0.5, 0.25, 0.25), seed=0)
    kinds = ds.kinds()
    for kind in set(kinds):
        if (kinds == kind).sum() >= 3:
            assert all(np.isin(np.flatnonzero(kinds == kind), part).any() for part in (sp.train, sp.val, sp.test))


def test_reward_integral_is_the_windows_row_rewards_times_h(ds):
    rng = np.random.default_rng(0)
    for k in (1, 4, 25):
        starts = np.flatnonzero(ds.sequence_mask(k, 3))
        start = rng.choice(starts, size=min(16, len(starts)), replace=False)
        batch = ds.gather(start, np.full(len(start), k), 3)
        for t in range(3):
            for b, s in enumerate(start):
                lo = s + t * k  # the window's rows lo+1 .. lo+k, each labelled on arrival
                want = float(ds.reward[lo + 1 : lo + k + 1].astype(np.float64).sum() * ds.physics_dt)
                assert float(batch.reward_integral[t, b]) == pytest.approx(want, rel=1e-5)
        assert torch.isfinite(batch.reward_integral).all()
        # at k = 1 the integral is the end reward times h
        if k == 1:
            assert torch.allclose(batch.reward_integral, batch.reward * ds.physics_dt, rtol=1e-6)


def test_per_period_samples_each_episode_at_its_own_period_from_its_decisions(tmp_path):
    """--dt.per period: every sequence is at its episode's recorded control period and starts at a
    decision, so every step's action was chosen at that step's start; other stores are refused."""
    path = record_store(tmp_path / "p.zarr", episodes=4, length=0.3, physics_dt=0.0025, schedule="period",
                        period_draw="choice", periods=[0.01, 0.05], decisions=6, policy="random")
    ds = Dataset.load(path)
    sampler = SequenceSampler(ds, None, 3, DtSampler.loguniform(0.005, 0.1, per="period"), batch_size=64, seed=0)
    start, k = sampler.sample_indices(200)
    own = np.array([int(str(ds.store.meta("schedule")[e]).split(":")[1]) for e in ds.episode_of_row[start]])
    assert set(k.tolist()) == {4, 20} and np.array_equal(k, own)
    assert ((start - ds.starts[ds.episode_of_row[start]]) % k == 0).all()  # on the episode's decision grid
    _, k = SequenceSampler(ds, None, 3, DtSampler.fixed(0.05, per="period"), seed=1).sample_indices(50)
    assert set(k.tolist()) == {20}  # a fixed Δt takes only the episodes recorded at it
    with pytest.raises(UserError, match="one control period"):
        SequenceSampler(Dataset.load(record_store(tmp_path / "a.zarr", episodes=2, length=0.3)), None, 3,
                        DtSampler.loguniform(0.005, 0.05, per="period"))
