"""Multi-Δt prediction error: the truth scores zero, references score what they should, CLI runs."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluate.common.grids import parse_grid
from evaluate.common.metrics import frame_scale, rmse_with_ci, squared_errors
from evaluate.prediction_error.cli import (
    COLUMNS,
    PredictionErrorConfig,
    evaluate,
    score,
)
from evaluate.prediction_error.references import (
    ConstantVelocity,
    Hold,
    Linear,
    Rollout,
    sequence_rows,
)
from tawm_data.common.errors import UserError
from tawm_data.resampling.resample import Dataset


class Truth:
    """The simulator's own answer: the recorded frames."""

    name, kind = "truth", "reference"

    def fit(self, ds, train, ks):
        pass

    def rollout(self, ds, start, k, horizon):
        return Rollout(ds.frame[sequence_rows(start, k, horizon)].astype(np.float64))


@pytest.fixture(scope="module")
def ds(small_store):
    return Dataset.load(small_store)


def _starts(ds, k, horizon):
    return np.flatnonzero(ds.sequence_mask(k, horizon))[:: 7][:200]


def test_truth_scores_zero_and_hold_does_not(ds):
    k, horizon = 10, 4
    start, scale = _starts(ds, k, horizon), frame_scale(ds.frame)
    truth = pd.DataFrame(score(Truth(), ds, start, k, horizon, scale, seed=0))
    hold = pd.DataFrame(score(Hold(), ds, start, k, horizon, scale, seed=0))
    assert (truth.value == 0).all()
    moved = hold[(hold.horizon >= 1) & (hold.group == "overall")]
    assert (moved.value > 0).all() and (hold[hold.horizon == 0].value == 0).all()
    assert moved.sort_values("horizon").value.is_monotonic_increasing


class Shifted(Truth):
    """The truth moved by one known offset per horizon step, as a uniformly shifted latent reads out."""

    name = "shifted"

    def rollout(self, ds, start, k, horizon):
        roll = super().rollout(ds, start, k, horizon)
        return Rollout(roll.frames + 0.1 * np.arange(horizon + 1)[:, None, None])


def test_a_known_offset_counts_in_the_frame_error_and_not_once_removed(ds):
    k, horizon = 10, 3
    start, scale = _starts(ds, k, horizon), frame_scale(ds.frame)
    rows = pd.DataFrame(score(Shifted(), ds, start, k, horizon, scale, seed=0, offset_removed=True))
    late = rows[(rows.horizon == 3) & (rows.group == "overall")].set_index("metric").value
    assert late["frame_rmse"] > 0.1 and late["frame_rmse_offset_removed"] < 1e-6
    hold = pd.DataFrame(score(Hold(), ds, start, k, horizon, scale, seed=0, offset_removed=True))
    moved = hold[(hold.horizon == 3) & (hold.group == "overall")].set_index("metric").value
    assert 0 < moved["frame_rmse_offset_removed"] <= moved["frame_rmse"]  # what varies is still an error
    assert "frame_rmse_offset_removed" not in set(pd.DataFrame(score(Hold(), ds, start, k, horizon, scale, seed=0)).metric)


class OneEpisode:
    """A store-like single episode of the given frames (what the references read)."""

    def __init__(self, frame: np.ndarray) -> None:
        self.frame = frame.astype(np.float32)
        self.goal = np.zeros((1, 3), np.float32)
        self.starts = np.array([0])
        self.episode_of_row = np.zeros(len(frame), dtype=np.int32)

    def obs_at(self, rows, k):
        return Dataset.obs_at(self, rows, k)


def test_constant_velocity_is_exact_on_a_linear_trajectory(ds):
    ramp = OneEpisode(np.arange(40)[:, None] * np.ones((1, 18)))
    roll = ConstantVelocity().rollout(ramp, np.array([10]), 3, 5)
    assert np.allclose(roll.frames[:, 0, 0], [10, 13, 16, 19, 22, 25])


def test_constant_velocity_does_not_extrapolate_a_quaternion_sign_jump():
    angle = 0.01 * np.arange(40)  # object 1 turns slowly about z; Meta-World's sign jumps at row 20
    frame = np.zeros((40, 18))
    frame[:, 9], frame[:, 10] = np.sin(angle / 2), np.cos(angle / 2)
    frame[20:, 7:11] *= -1
    turning = OneEpisode(frame)
    roll = ConstantVelocity().rollout(turning, np.array([20]), 1, 2)  # the previous frame lies across the jump
    step = turning.frame[20, 7:11].astype(np.float64) - (-turning.frame[19, 7:11])
    assert np.allclose(roll.frames[1, 0, 7:11], turning.frame[20, 7:11] + step)
    assert np.abs(roll.frames[2, 0, 7:11] - turning.frame[22, 7:11]).max() < 1e-4


def test_linear_reference_beats_hold_at_one_step(ds):
    k = 20
    train = ds.split(seed=0, stratify=False).train  # the training episodes the 2x margin was measured with
    lin = Linear()
    lin.fit(ds, train, [k])
    start, scale = _starts(ds, k, 1), frame_scale(ds.frame)
    err = {p.name: squared_errors(p.rollout(ds, start, k, 1).frames[1], ds.frame[start + k], scale)["overall"].mean()
           for p in (lin, Hold())}
    assert err["linear"] < 0.5 * err["hold"]


def test_linear_fit_is_no_worse_than_hold_on_its_own_training_transitions(ds):
    # hold is the linear map W = 0, so least squares cannot do worse on the rows it was fit on
    # (up to its small ridge term).
    k = 20
    train = ds.split(seed=0, stratify=False).train
    lin = Linear()
    lin.fit(ds, train, [k])
    start = np.flatnonzero(ds.sequence_mask(k, 1, train))
    err = {p.name: ((p.rollout(ds, start, k, 1).frames[1] - ds.frame[start + k]) ** 2).mean() for p in (lin, Hold())}
    assert err["linear"] < err["hold"]


def test_bootstrap_interval_brackets_the_value_and_resamples_episodes():
    rng = np.random.default_rng(0)
    se, episode = rng.exponential(size=600), np.repeat(np.arange(6), 100)
    v, lo, hi, n = rmse_with_ci(se, episode)
    assert lo < v < hi and n == 600
    assert np.isnan(rmse_with_ci(se, np.zeros(600))[1])  # one episode: no interval


def test_grid_parsing():
    assert parse_grid(["paper"]) == [0.001, 0.0025, 0.005, 0.01, 0.02, 0.03, 0.05]
    assert parse_grid(["5ms", "0.02s"]) == [0.005, 0.02]
    with pytest.raises(UserError, match="unit"):
        parse_grid(["5"])


def _grid_with_test_data(ds):
    """Grid Δt (ms) with default-horizon sequences in this small store's test episodes."""
    from evaluate.prediction_error.cli import default_horizon

    test = ds.split().test
    return [ms for ms in (1, 2.5, 5, 10, 12.5, 20, 30, 50)
            if ds.sequence_mask(round(ms / 1000 / ds.physics_dt), default_horizon(ms / 1000), test).any()]


def test_references_only_table_has_the_documented_shape(small_store, ds, tmp_path):
    grid = _grid_with_test_data(ds)
    assert len(grid) >= 3
    cfg = PredictionErrorConfig(store=small_store, dt_grid=[f"{ms}ms" for ms in grid], samples=64, out=tmp_path)
    df = evaluate(cfg)
    assert list(df.columns) == COLUMNS
    assert set(df.model) == {"hold", "constant-velocity", "linear"}
    assert set(df.dt_ms.round(6)) == set(grid)
    steps = df[df.horizon <= df.dt_ms.map(lambda ms: min(10, round(250 / ms)))].groupby("dt_ms").horizon.max()
    assert steps.to_dict() == {ms: min(10, round(250 / ms)) for ms in grid}  # every step to the step horizon
    assert (df.horizon_ms == df.horizon * df.dt_ms).all()
    assert {"hand", "gripper", "overall"} <= set(df.group)


def test_cli_end_to_end_and_bad_input(small_store, ds, tmp_path):
    out = tmp_path / "pe"
    grid = [f"{ms}ms" for ms in _grid_with_test_data(ds)[:2]]
    res = subprocess.run([sys.executable, "-m", "evaluate.prediction_error", "--store", str(small_store),
                          "--dt-grid", *grid, "--samples", "32", "--out", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    for name in ("prediction_error.csv", "prediction_error.parquet", "error_vs_dt.png", "error_vs_horizon.png",
                 "summary.md", "provenance.json"):
        assert (out / name).exists(), name
    assert "| hold" in (out / "summary.md").read_text()
    bad = subprocess.run([sys.executable, "-m", "evaluate.prediction_error", "--store", str(small_store),
                          "--dt-grid", "1.2ms", "--out", str(tmp_path / "bad")], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and "not a whole multiple" in bad.stderr and not (tmp_path / "bad").exists()
    missing = subprocess.run([sys.executable, "-m", "evaluate.prediction_error", "--store", str(small_store),
                              "--models", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "bad")],
                             capture_output=True, text=True, timeout=600)
    assert missing.returncode == 2 and "nope.pt not found" in missing.stderr


def test_a_confidence_interval_over_fewer_than_five_episodes_is_refused():
    rng = np.random.default_rng(0)
    se = rng.exponential(size=400)
    assert np.isnan(rmse_with_ci(se, np.repeat(np.arange(4), 100))[1:3]).all()
    assert np.isfinite(rmse_with_ci(se, np.repeat(np.arange(5), 80))[1:3]).all()


class Worse:
    """Hold plus a constant offset: worse than hold at every Δt and horizon."""

    name, kind = "worse", "reference"

    def fit(self, ds, train, ks):
        pass

    def rollout(self, ds, start, k, horizon):
        return Rollout(Hold().rollout(ds, start, k, horizon).frames + ds.frame.std(0))


def test_summary_marks_a_predictor_worse_than_hold_and_scores_skill(ds):
    from evaluate.prediction_error.cli import skill_rows
    from evaluate.prediction_error.summary import WORSE, markdown_summary

    rows, episodes = [], {}
    for ms in (5, 12.5):
        k = round(ms / 1000 / ds.physics_dt)
        start, scale = _starts(ds, k, 10), frame_scale(ds.frame)
        episodes[ms] = len(np.unique(ds.episode_of_row[start]))
        for pred in (Hold(), ConstantVelocity(), Truth(), Worse()):
            rows += score(pred, ds, start, k, 10, scale, seed=0)
    df = pd.DataFrame(rows, columns=COLUMNS)
    df = pd.concat([df, skill_rows(df)], ignore_index=True)
    skill = df[(df.metric == "frame_skill_hold") & (df.group == "overall")]
    assert (skill[skill.model == "truth"].value == 1).all() and (skill[skill.model == "worse"].value < 0).all()
    frame = df[df.metric == "frame_rmse"]
    assert (frame.episodes == frame.dt_ms.map(episodes)).all()  # each row says how many episodes it pools
    text = markdown_summary(df, [50.0])
    headline = text[text.index("## 50 ms ahead"):].split("\n\n")[2]
    (worse,) = [ln for ln in headline.splitlines() if ln.startswith("| worse")]
    (truth,) = [ln for ln in headline.splitlines() if ln.startswith("| truth")]
    assert worse.count(WORSE) == 2 and WORSE not in truth
    assert "- worse, 50 ms ahead: Δt = 5, 12.5 ms" in text and "- truth" not in text
    # without hold in the table the summary says so rather than that nothing loses to it
    alone = markdown_summary(df[df.model == "worse"], [50.0])
    assert "`hold` was not scored here" in alone and "No predictor loses to hold" not in alone


def test_scored_split_val_predicts_the_validation_episodes_only(ds):
    from evaluate.prediction_error.cli import _episodes

    split = ds.split(PredictionErrorConfig.split)
    for scored, want in (("test", split.test), ("val", split.val)):
        cfg = PredictionErrorConfig(scored_split=scored)
        train, episodes = _episodes(ds, cfg, [])
        assert sorted(episodes) == sorted(want)
        # the readout and the linear reference fit on train: neither held-out split is in it
        assert not set(train) & (set(split.val) | set(split.test))

    class Checkpoint:  # a model carrying its own split (as a trained checkpoint does)
        test_episodes, val_episodes = [0], [1, 2]

    assert _episodes(ds, PredictionErrorConfig(scored_split="val"), [Checkpoint()])[1].tolist() == [1, 2]


def test_a_dimension_that_only_jitters_is_left_out_of_the_errors():
    from evaluate.common.metrics import group_dims

    rng = np.random.default_rng(0)
    frames = np.zeros((500, 18))
    frames[:, 0] = rng.normal(0.0, 0.1, 500)  # hand x moves
    frames[:, 7] = 1e-5 * rng.normal(size=500)  # a quaternion component that only jitters
    scale = frame_scale(frames)
    assert scale[0] > 0 and scale[7] == 0 and "object_quat" not in group_dims(scale)
    # a readout 1e-5 off on the jittering dimension costs nothing, 0.1 off on the hand costs 1 std
    pred = frames.copy()
    pred[:, 7] += 1e-5
    assert squared_errors(pred, frames, scale)["overall"].max() == 0.0
    pred[:, 0] += scale[0]
    assert np.allclose(squared_errors(pred, frames, scale)["overall"], 1.0)


class SignFlipped(Truth):
    """The recorded frames with both object quaternions negated: the same orientations."""

    name = "sign-flipped"

    def rollout(self, ds, start, k, horizon):
        frames = ds.frame[sequence_rows(start, k, horizon)].astype(np.float64)
        frames[..., 7:11] *= -1
        frames[..., 14:18] *= -1
        return Rollout(frames)


def test_an_orientation_is_scored_up_to_its_quaternion_sign(ds):
    k, horizon = 10, 2
    start, scale = _starts(ds, k, horizon), frame_scale(ds.frame)
    assert scale[7:11].max() > 0  # the store's object turns, so its quaternion is scored
    up_to_sign = pd.DataFrame(score(SignFlipped(), ds, start, k, horizon, scale, seed=0))
    signed = pd.DataFrame(score(SignFlipped(), ds, start, k, horizon, scale, seed=0, quaternion_error="signed"))
    assert (up_to_sign.value == 0).all()
    quat = signed[signed.group == "object_quat"]
    assert (quat.value > 1).all()  # 2|q| in units of a std
    assert (signed[signed.group == "hand"].value == 0).all()


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=50, deadline=None)
def test_the_sign_chosen_is_the_nearer_and_the_truths_own_sign_does_not_matter(seed):
    from evaluate.common.metrics import nearer_sign

    rng = np.random.default_rng(seed)
    pred, true = rng.normal(size=(2, 64, 18))
    scale = rng.uniform(0.1, 2.0, 18)
    scale[rng.integers(0, 18, 3)] = 0.0  # static dimensions weigh nothing
    flipped = true.copy()
    flipped[:, 7:11] *= -1
    flipped[:, 14:18] *= -1
    a, b = squared_errors(pred, nearer_sign(pred, true, scale), scale), squared_errors(pred, nearer_sign(pred, flipped, scale), scale)
    signed = squared_errors(pred, true, scale)
    for g in a:
        assert np.allclose(a[g], b[g]) and (a[g] <= signed[g] + 1e-12).all()
    assert np.array_equal(nearer_sign(pred, true, scale)[:, :7], true[:, :7])  # only the quaternions change


def test_references_scored_alone_see_the_test_episodes_of_a_default_trained_model(ds):
    from evaluate.prediction_error.cli import _episodes
    from tawm_models.config import TrainConfig

    cfg = TrainConfig()
    trained = ds.split(cfg.split_fractions, cfg.split_seed)  # what tawm_models.train splits by
    train, test = _episodes(ds, PredictionErrorConfig(), [])
    assert test.tolist() == trained.test.tolist()
    assert train.tolist() == trained.train.tolist()
