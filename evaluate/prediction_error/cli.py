"""``python -m evaluate.prediction_error``: multi-Δt open-loop prediction error on test episodes.

For every Δt and predictor (checkpoints and the reference floors) it rolls out open loop from
sampled test sequences with the recorded actions and scores each horizon in observation space:
normalised RMSE per physical group with episode-bootstrap CIs, latent models' extra errors, and
skill against ``hold`` and ``constant-velocity``. Writes a tidy table, figures and a summary.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
import tyro
from tqdm import tqdm

from evaluate.common.grids import parse_grid
from evaluate.common.metrics import frame_scale, nearer_sign, rmse_with_ci, squared_errors
from evaluate.common.outputs import write_provenance, write_table
from evaluate.prediction_error.references import REFERENCES, Predictor, sequence_rows
from tawm_data.common.errors import UserError, cli_main
from tawm_data.common.paths import check_writable
from tawm_data.common.units import format_ms, parse_time
from tawm_data.resampling.resample import Dataset
from tawm_models.config import TrainConfig
from tawm_models.loaded.periods import Period

COLUMNS = ["model", "kind", "mode", "task", "dt_ms", "horizon", "horizon_ms", "metric", "group", "value", "ci_low",
           "ci_high", "n", "episodes", "note"]
SKILL_REFS = {"hold": "hold", "constant-velocity": "cv"}
"""Frame-space skill references and the suffix of their metric (``frame_skill_hold``, ...)."""


@dataclass
class PredictionErrorConfig:
    """Score world models and reference predictors across control periods Δt."""

    store: Path = Path("data/lever-pull-v3.zarr")
    """The store whose test episodes are predicted."""
    models: list[Path] = field(default_factory=list)
    """Model checkpoints (time-aware, fixed-Δt, MTS3); none: only the references run."""
    dt_grid: list[str] = field(default_factory=lambda: ["paper"])
    """Δt values with units (1ms 2.5ms ...) or the word 'paper' (1, 2.5, 5, 10, 20, 30, 50 ms)."""
    horizon: int = 0
    """Open-loop steps scored at every step; 0: 0.25 s or 10 steps, whichever is fewer."""
    physical_horizons: list[str] = field(default_factory=lambda: ["50ms", "100ms", "250ms"])
    """Fixed times ahead scored at every Δt (nearest whole number of steps), for the headline tables."""
    episodes: int = 0
    """Use at most this many test episodes (0: all of them)."""
    scored_split: Literal["test", "val"] = "test"
    """Whose episodes are predicted: test, or val to choose settings without looking at test."""
    samples: int = 256
    """Sequences sampled per Δt (seeded)."""
    split: tuple[float, float, float] = TrainConfig.split_fractions
    """Train/val/test fractions used when no checkpoint carries its split (the trainer's default)."""
    split_seed: int = TrainConfig.split_seed
    """Seed of that split (the trainer's default)."""
    references: list[str] = field(default_factory=lambda: list(REFERENCES))
    """Reference predictors: hold, constant-velocity, linear."""
    out: Path = Path("results/prediction_error")
    """Output folder (table, figures, summary, provenance)."""
    device: str = "auto"
    """Torch device for models: auto, cpu or cuda."""
    readout: str = "linear"
    """Latent -> frame readout fitted per latent model on the training split: linear or mlp."""
    readout_anchor: Literal["start", "none"] = "start"
    """A latent model's predicted frame: start = s_0 + R(z_t) - R(z_0) (docs/decisions.md), none = R(z_t)."""
    adjust: Literal["round", "ceil"] = "round"
    """The adjusted mode's count: round (docs/decisions.md) or ceil (the authors' planner)."""
    quaternion_error: Literal["up-to-sign", "signed"] = "up-to-sign"
    """Object quaternions scored up to sign (q and -q are one rotation; docs/decisions.md) or signed."""
    offset_removed: bool = False
    """Also score frames with each dimension's mean error over the scored sequences removed."""
    seed: int = 0
    """Seed of the sequence sampling and the bootstrap."""
    allow_other_store: bool = False
    """Score checkpoints trained on another store instead of refusing them (noted in each row)."""


def default_horizon(dt: float) -> int:
    return max(1, min(10, int(round(0.25 / dt))))


def sample_starts(ds: Dataset, k: int, horizon: int, episodes: np.ndarray, n: int, seed: int,
                  masks: list[np.ndarray] = ()) -> np.ndarray:
    """Seeded starts of exact sequences, restricted to the rows every ``masks`` allows."""
    valid = ds.sequence_mask(k, horizon, episodes)
    for mask in masks:
        valid &= mask
    valid = np.flatnonzero(valid)
    rng = np.random.default_rng([seed, k, horizon])
    return np.sort(rng.choice(valid, size=min(n, len(valid)), replace=False))


def physical_steps(dt: float, horizons: list[float]) -> list[int]:
    """Steps of Δt nearest each physical horizon (at least 1)."""
    return sorted({max(1, int(round(t / dt))) for t in horizons})


def _row(base: dict, horizon: int, metric: str, group: str, se: np.ndarray, episode: np.ndarray, seed: int) -> dict:
    v, lo, hi, n = rmse_with_ci(se, episode, seed=seed)
    return {**base, "horizon": horizon, "horizon_ms": horizon * base["dt_ms"], "metric": metric, "group": group,
            "value": v, "ci_low": lo, "ci_high": hi, "n": n}


def score(pred: Predictor, ds: Dataset, start: np.ndarray, period: Period, horizon: int, scale: np.ndarray,
          seed: int, mode: str = "", note: str = "", horizons: set[int] | None = None,
          quaternion_error: str = "up-to-sign", offset_removed: bool = False) -> list[dict]:
    """Tidy rows for one predictor at one Δt, at ``horizons`` (default: every step 0..horizon)."""
    roll = pred.rollout(ds, start, period, horizon)
    rows_idx = sequence_rows(start, period.k, horizon)
    truth = ds.frame[rows_idx].astype(np.float64)
    episode = ds.episode_of_row[start]
    base = {"model": pred.name, "kind": pred.kind, "mode": mode, "task": ds.task,
            "dt_ms": period.seconds * 1000, "episodes": len(np.unique(episode)), "note": note}
    keep = set(range(horizon + 1)) if horizons is None else set(horizons)
    out = []
    for m in sorted(keep):
        frames = {"frame_rmse": (roll.frames[m], truth[m])}
        if roll.readout_truth is not None:  # latent models: readout floor and dynamics alone
            frames["readout_rmse"] = (roll.readout_truth[m], truth[m])
            frames["frame_rmse_dynamics"] = (roll.frames[m], roll.readout_truth[m])
        for metric, (p, t) in frames.items():
            if quaternion_error == "up-to-sign":
                t = nearer_sign(p, t, scale)
            for group, se in squared_errors(p, t, scale).items():
                out.append(_row(base, m, metric, group, se, episode, seed))
            if offset_removed and metric == "frame_rmse":  # a shifted latent's readout errs by one offset
                for group, se in squared_errors(p - (p - t).mean(axis=0, keepdims=True), t, scale).items():
                    out.append(_row(base, m, "frame_rmse_offset_removed", group, se, episode, seed))
        if m == 0:
            continue
        if roll.reward is not None:
            se = (roll.reward[m - 1] - ds.reward[rows_idx[m]]) ** 2
            out.append(_row(base, m, "reward_rmse", "reward", se, episode, seed))
        for metric, err in (("latent_rmse", roll.latent_error), ("latent_hold_rmse", roll.latent_hold_error),
                            ("latent_cv_rmse", roll.latent_cv_error)):
            if err is not None:
                out.append(_row(base, m, metric, "latent", err[m - 1], episode, seed))
    return out


def skill_rows(df: pd.DataFrame) -> pd.DataFrame:
    """Skill 1 - err/err_ref of each frame and latent RMSE row against its references (no CI)."""
    key = ["dt_ms", "horizon", "group"]
    frame = df[(df.metric == "frame_rmse") & (df.horizon > 0)]
    parts = []
    for ref, suffix in SKILL_REFS.items():
        r = frame[frame.model == ref][key + ["value"]].rename(columns={"value": "ref"})
        if len(r):
            parts.append(frame.merge(r, on=key).assign(metric=f"frame_skill_{suffix}"))
    lat = df[df.metric == "latent_rmse"]
    for metric, suffix in (("latent_hold_rmse", "hold"), ("latent_cv_rmse", "cv")):
        r = df[df.metric == metric][["model", "mode"] + key + ["value"]].rename(columns={"value": "ref"})
        parts.append(lat.merge(r, on=["model", "mode"] + key).assign(metric=f"latent_skill_{suffix}"))
    if not parts:
        return pd.DataFrame(columns=COLUMNS)
    out = pd.concat(parts, ignore_index=True)
    out["value"] = 1 - out.value / out.ref.where(out.ref > 0)
    out["ci_low"] = out["ci_high"] = np.nan
    return out[COLUMNS]


def readout_rows(models: list, task: str) -> list[dict]:
    """The readout's fit (train) and held-out errors, one row each per latent model (no Δt)."""
    out = []
    for m in models:
        for split, v in (getattr(m, "readout_errors", None) or {}).items():
            out.append({"model": m.name, "kind": m.kind, "mode": "", "task": task, "dt_ms": np.nan, "horizon": 0,
                        "horizon_ms": 0.0, "metric": f"readout_{split}_rmse", "group": "overall", "value": v,
                        "ci_low": np.nan, "ci_high": np.nan, "n": np.nan, "episodes": np.nan,
                        "note": "; ".join(n for n in (f"readout={m.readout_kind}", f"anchor={m.anchor}",
                                                      getattr(m, "store_note", "")) if n)})
    return out


def _grid(cfg: PredictionErrorConfig, models: list) -> tuple[list[float], list[float]]:
    """The grid with every model's training Δt added; returns (grid, the Δt that were added)."""
    grid = parse_grid(cfg.dt_grid)
    added = sorted({m.train_dt for m in models if getattr(m, "train_dt", None) is not None
                    and not any(abs(m.train_dt - d) < 1e-9 for d in grid)})
    return sorted(grid + added), added


def _horizons(ds: Dataset, cfg: PredictionErrorConfig, dt: float, k: int, test: np.ndarray) -> tuple[int, set[int]]:
    """Rollout length and horizons scored at Δt: every step, plus the physical horizons that fit."""
    steps = cfg.horizon or default_horizon(dt)
    phys = physical_steps(dt, [parse_time(t) for t in cfg.physical_horizons])
    while phys and phys[-1] > steps and not ds.sequence_mask(k, phys[-1], test).any():
        phys.pop()
    return max([steps, *phys]), set(range(steps + 1)) | set(phys)


def evaluate(cfg: PredictionErrorConfig) -> pd.DataFrame:
    parse_grid(cfg.dt_grid)  # bad times are refused before anything is loaded
    for t in cfg.physical_horizons:
        parse_time(t)
    if not cfg.store.exists():
        raise UserError(f"store {cfg.store} not found: record it with python -m tawm_data.collect")
    for p in cfg.models:
        if not p.exists():
            raise UserError(f"model checkpoint {p} not found: train one with python -m tawm_models.train")
    unknown = set(cfg.references) - set(REFERENCES)
    if unknown:
        raise UserError(f"unknown reference predictor(s) {sorted(unknown)}: use {', '.join(REFERENCES)}")
    check_writable(cfg.out, "--out")
    ds = Dataset.load(cfg.store)
    from evaluate.prediction_error.models import load_models  # torch is only needed with models

    models = load_models(cfg.models, ds, cfg.device, cfg.readout, cfg.allow_other_store, cfg.adjust,
                         cfg.readout_anchor)
    train, test = _episodes(ds, cfg, models)
    grid, added = _grid(cfg, models)
    periods, unscored = {}, []
    for dt in grid:
        try:  # the data layer's stride, carried with its seconds from here on
            periods[dt] = Period(ds.check_dt(dt, cfg.horizon or default_horizon(dt), test), ds.physics_dt)
        except UserError as err:
            if dt not in added:
                raise
            tqdm.write(f"note: a model's training Δt {format_ms(dt)} is not scored: {err}")
            unscored.append(f"{format_ms(dt)} ({err})")
    scale = frame_scale(ds.frame[np.isin(ds.episode_of_row, train)])
    refs = [REFERENCES[name]() for name in cfg.references]
    for pred in tqdm([*refs, *models], desc="fit", leave=False):
        pred.fit(ds, train, sorted({p.k for p in periods.values()}))
    rows = readout_rows(models, ds.task)
    for dt, period in tqdm(periods.items(), desc="prediction error"):
        horizon, keep = _horizons(ds, cfg, dt, period.k, test)
        # models that need history before a start (a context) restrict every predictor's starts
        need = [m for m in models if hasattr(m, "context_mask")]
        start = sample_starts(ds, period.k, horizon, test, cfg.samples, cfg.seed,
                              [m.context_mask(ds, period, horizon) for m in need])
        if len(start) == 0:
            raise UserError(f"no test sequence of {horizon} steps at Δt = {format_ms(dt)} has the context "
                            f"{', '.join(m.name for m in need)} needs before it: drop {format_ms(dt)} from --dt-grid")
        for pred in refs:
            rows += score(pred, ds, start, period, horizon, scale, cfg.seed, horizons=keep,
                          quaternion_error=cfg.quaternion_error, offset_removed=cfg.offset_removed)
        for model in models:
            for mode, note in model.modes(period):
                model.mode = mode
                rows += score(model, ds, start, period, horizon, scale, cfg.seed, mode.name,
                              "; ".join(n for n in (note, model.store_note) if n), horizons=keep,
                              quaternion_error=cfg.quaternion_error, offset_removed=cfg.offset_removed)
    df = pd.DataFrame(rows, columns=COLUMNS)
    df = pd.concat([df, skill_rows(df)], ignore_index=True)
    df.attrs["other_store"] = {m.name: m.store_note for m in models if m.store_note}
    df.attrs["dataset_fingerprint"] = ds.fingerprint
    df.attrs["scored_split"] = cfg.scored_split
    df.attrs["unscored_train_dt"] = unscored
    return df


def _episodes(ds: Dataset, cfg: PredictionErrorConfig, models: list) -> tuple[np.ndarray, np.ndarray]:
    """Training and scored episodes: a checkpoint's own split when it has one (all must agree)."""
    splits = {(tuple(m.test_episodes), tuple(m.val_episodes)) for m in models
              if getattr(m, "test_episodes", None) is not None}
    if len(splits) > 1:
        raise UserError("the checkpoints were trained on different splits of this store; evaluate them separately")
    split = ds.split(cfg.split, cfg.split_seed)
    test, val = (np.array(sorted(e)) for e in splits.pop()) if splits else (split.test, split.val)
    train = np.setdiff1d(np.arange(ds.n_episodes), np.concatenate([test, val]))
    scored = test if cfg.scored_split == "test" else val
    if cfg.episodes:
        scored = scored[: cfg.episodes]
    if len(scored) == 0:
        raise UserError(f"{cfg.store} has no {cfg.scored_split} episodes: record more episodes")
    return train, scored


def write_outputs(df: pd.DataFrame, cfg: PredictionErrorConfig) -> dict[str, Path]:
    from evaluate.prediction_error.plots import plot_vs_dt, plot_vs_horizon
    from evaluate.prediction_error.summary import markdown_summary

    cfg.out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": cfg.out / "prediction_error.csv", "parquet": cfg.out / "prediction_error.parquet",
             "figure_dt": cfg.out / "error_vs_dt.png", "figure_horizon": cfg.out / "error_vs_horizon.png",
             "summary": cfg.out / "summary.md", "provenance": cfg.out / "provenance.json"}
    write_table(df, cfg.out / "prediction_error")
    plot_vs_dt(df, paths["figure_dt"])
    plot_vs_horizon(df, paths["figure_horizon"])
    paths["summary"].write_text(markdown_summary(df, [parse_time(t) * 1000 for t in cfg.physical_horizons]))
    # evaluate() records the fingerprint of the store it scored; reloading the store costs seconds.
    fingerprint = df.attrs.get("dataset_fingerprint") or Dataset.load(cfg.store).fingerprint
    write_provenance(paths["provenance"], cfg, dataset_fingerprint=fingerprint,
                     other_store=df.attrs.get("other_store", {}))
    return paths


@cli_main
def main() -> None:
    cfg = tyro.cli(PredictionErrorConfig)
    df = evaluate(cfg)
    paths = write_outputs(df, cfg)
    print(f"table: {paths['csv']} (+ .parquet); figures: {paths['figure_dt']}, {paths['figure_horizon']}; "
          f"summary: {paths['summary']}  [{len(df)} rows, grid {', '.join(format_ms(d / 1000) for d in sorted(df.dt_ms.dropna().unique()))}]")

