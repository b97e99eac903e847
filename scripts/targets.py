"""The offline recipe's targets on held-out test episodes: each target, its figure, met or missed.

Reads the tables the evaluation CLIs wrote (``python -m evaluate.prediction_error``, ``python -m
evaluate.closed_loop``) and computes the one figure they do not report, the time-aware model's
latent skill over a latent-hold predictor (z' = h(s)) one step ahead, on the checkpoint's own
test episodes::

    python scripts/targets.py --tawm runs/main-tawm-lever-pull-v3 --fixed runs/main-fixed-lever-pull-v3 \\
        --prediction results/prediction_error/lever-pull-v3 [--mts3 RUN --mts3-prediction DIR] \\
        [--closed-loop results/closed_loop/lever-pull-v3 ...]

The frame-error targets use the horizon closest to 0.25 s of simulated time at each Δt (the
prediction tables must hold it: ``--horizon`` of the CLI), the time-aware/fixed ratio the CLI's
own longest horizon (0.25 s or 10 steps, whichever is fewer); a target whose figures are absent
from the tables given is reported as "not measured", never as met.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import torch
import tyro

from evaluate.prediction_error.cli import default_horizon
from tawm_data.common.errors import cli_main
from tawm_data.resampling.resample import Dataset
from tawm_models.checkpoint import load_world_model

GRID_MS = (1.0, 2.5, 5.0, 10.0, 20.0, 30.0, 50.0)  # the paper's grid
PHYSICAL_HORIZON_S = 0.25


@dataclass
class TargetsConfig:
    """Print the offline recipe's targets with their figures."""

    tawm: Path
    """Time-aware run folder (its selected checkpoint is used) or checkpoint file."""
    fixed: Path
    """Fixed-Δt run folder or checkpoint file."""
    prediction: list[Path] = field(default_factory=list)
    """Output folders of python -m evaluate.prediction_error holding both models and the references."""
    mts3: Path | None = None
    """MTS3 run folder (optional)."""
    mts3_prediction: list[Path] = field(default_factory=list)
    """Prediction-error folders holding the MTS3 model and hold at its training Δt."""
    closed_loop: list[Path] = field(default_factory=list)
    """Output folders of python -m evaluate.closed_loop run on the time-aware model alone (mppi, policy,
    expert; the expert in every folder)."""
    closed_loop_model: str | None = None
    """Count only the controllers of this model label (for folders holding several models)."""
    samples: int = 100_000
    """Test transitions per Δt for the latent skill (seeded sample; the default takes every one the
    default stores hold): per-transition errors are heavy-tailed, so small samples mislead
    (lever-pull's test split at 5 ms: -0.52 from 256, +0.24 from 2 048, +0.15 from all)."""
    store: Path | None = None
    """The time-aware model's store, for the latent skill (default: the path its checkpoint
    records, which is relative to the folder it was trained from)."""


def horizon_steps(dt_ms: float) -> int:
    return max(1, int(round(PHYSICAL_HORIZON_S * 1e3 / dt_ms)))


@torch.no_grad()
def latent_skills(run: Path, dts_ms: list[float], samples: int, store: Path | None = None) -> dict[str, float | None]:
    """1 - MSE(D(h(s), a, Δt), h(s')) / MSE(h(s), h(s')) on the checkpoint's test episodes at each
    Δt (None where they hold no exact transition at it); the model and store are loaded once."""
    model, info = load_world_model(run, device="cpu")
    ds = Dataset.load(store or info["dataset"]["path"])
    test = np.asarray(info["dataset"]["split"]["test"])
    out: dict[str, float | None] = {}
    for dt_ms in dts_ms:
        k = ds.k_of(dt_ms / 1e3)
        starts = np.flatnonzero(ds.sequence_mask(k, 1, test))
        if len(starts) == 0:
            out[f"{dt_ms:g}ms"] = None
            continue
        starts = np.sort(np.random.default_rng(0).choice(starts, size=min(samples, len(starts)), replace=False))
        batch = ds.gather(starts, np.full(len(starts), k), 1)
        z, z_next = model.encode(batch.obs[0]), model.encode(batch.obs[1])
        z_pred = model.dynamics(z, batch.action[0], batch.dt)
        out[f"{dt_ms:g}ms"] = float(1.0 - (z_pred - z_next).square().mean() / (z - z_next).square().mean())
    return out


def _frame(tables: list[Path]) -> pd.DataFrame:
    # source: which table a row came from. Tables score different windows (a longer --horizon
    # needs longer exact sequences), so figures compared with each other come from one table.
    frames = [pd.read_csv(d / "prediction_error.csv").assign(source=i)
              for i, d in enumerate(tables) if (d / "prediction_error.csv").exists()]
    if not frames:
        return pd.DataFrame(columns=["model", "kind", "mode", "dt_ms", "horizon", "metric", "group", "value", "source"])
    df = pd.concat(frames)
    return df[(df.metric == "frame_rmse") & (df.group == "overall")]


def _at(df: pd.DataFrame, dt_ms: float, steps: int | None = None, **match) -> float | None:
    """The frame error at ``steps`` (default: 0.25 s) ahead, the lowest over ``match``'s rows of
    the first table that has them (every model's figure at a Δt and horizon then comes from the
    same windows, the tables being given in the same order)."""
    sel = df[np.isclose(df.dt_ms, dt_ms) & (df.horizon == (steps or horizon_steps(dt_ms)))]
    for key, value in match.items():
        sel = sel[sel[key] == value]
    if not len(sel):
        return None
    return float(sel[sel.source == sel.source.min()].value.min())  # min: the best mode of a fixed model


def _verdict(oks: list) -> bool | None:
    """missed if any figure misses, not measured if any is absent (and none misses), else met."""
    if any(ok is False for ok in oks):
        return False
    return None if not oks or None in oks else True


def _line(name: str, figures: dict, ok: bool | None) -> str:
    shown = ", ".join(f"{k}: {'n/a' if v is None else f'{v:.4f}'}" for k, v in figures.items())
    verdict = "not measured" if ok is None else ("met" if ok else "missed")
    return f"{verdict:>12} | {name} | {shown}"


def prediction_targets(cfg: TargetsConfig) -> list[str]:
    df = _frame(cfg.prediction)
    tawm, fixed = Path(cfg.tawm), Path(cfg.fixed)
    name = lambda p: p.parent.parent.name if p.suffix == ".pt" else p.name  # noqa: E731 (the CLI's model name)
    fixed_dt_ms = load_world_model(fixed, device="cpu")[0].train_dt * 1e3
    out = []
    skill = latent_skills(tawm, [d for d in GRID_MS if d >= 5], cfg.samples, cfg.store)
    out.append(_line("time-aware latent skill vs latent hold, H = 1, > 0 at every grid Δt >= 5 ms", skill,
                     _verdict([None if v is None else v > 0 for v in skill.values()])))
    figs, ok = {}, []
    for d in (g for g in GRID_MS if g >= 10):
        t, h, cv = _at(df, d, model=name(tawm)), _at(df, d, model="hold"), _at(df, d, model="constant-velocity")
        figs.update({f"{d:g}ms tawm": t, f"{d:g}ms hold": h, f"{d:g}ms cv": cv})
        ok.append(None if None in (t, h, cv) else t < h and t < cv)
    out.append(_line("time-aware frame error at 0.25 s below hold and constant-velocity, every Δt >= 10 ms", figs,
                     _verdict(ok)))
    figs, ok = {}, []
    for d in sorted({*GRID_MS, fixed_dt_ms}):
        steps = default_horizon(d / 1e3)
        t, f = _at(df, d, steps, model=name(tawm)), _at(df, d, steps, model=name(fixed))
        ratio = None if None in (t, f) else t / f
        far = max(d / fixed_dt_ms, fixed_dt_ms / d) >= 2
        if np.isclose(d, fixed_dt_ms) or far:
            figs[f"{d:g}ms"] = ratio
            ok.append(None if ratio is None else ratio <= (0.7 if far else 1.1))
    out.append(_line(f"time-aware / fixed-Δt frame error, 0.25 s or 10 steps (best mode): <= 0.7 at Δt >= 2x from "
                     f"{fixed_dt_ms:g} ms, <= 1.1 there", figs, _verdict(ok)))
    if cfg.mts3 is not None:
        m = _frame(cfg.mts3_prediction)
        mts3_ms = [float(v) for v in sorted(set(m.dt_ms))] if len(m) else []
        d = mts3_ms[0] if mts3_ms else None
        t = _at(m, d, model=name(Path(cfg.mts3))) if d else None
        h = _at(m, d, model="hold") if d else None
        out.append(_line(f"MTS3 frame error at its training Δt ({d} ms), 0.25 s, below hold", {"mts3": t, "hold": h},
                         None if None in (t, h) else t < h))
    return out


def closed_loop_targets(cfg: TargetsConfig) -> list[str]:
    paths = [d / "closed_loop.csv" for d in cfg.closed_loop if (d / "closed_loop.csv").exists()]
    if not paths:
        return [_line("closed loop: MPPI (time-aware) success >= 0.8 / policy prior >= 0.5 at 10-50 ms", {}, None)]
    df = pd.concat([pd.read_csv(p) for p in paths])
    df = df[(df.metric == "success_any") & (df.dt_ms >= 10 - 1e-9) & (df.dt_ms <= 50 + 1e-9)]
    expert = df[df.kind == "expert"].groupby(["task", "dt_ms"]).value.mean()
    cells = expert[expert >= 0.9].index
    out = []
    for kind, goal in (("mppi", 0.8), ("policy", 0.5)):
        sel = df[(df.kind == kind) & (df["mode"] == "time-aware") & df.plan_dt_ms.isna()]  # plans at the control Δt
        if cfg.closed_loop_model is not None:
            sel = sel[sel.model == cfg.closed_loop_model]
        sel = sel.set_index(["task", "dt_ms"]).value
        sel = sel[sel.index.isin(cells)]
        figs = {f"{t} {d:g}ms": float(v) for (t, d), v in sel.items()}
        mean = float(sel.groupby(level="dt_ms").mean().mean()) if len(sel) else None
        out.append(_line(f"closed loop: {kind} with the time-aware model, success at any step >= {goal} (mean over "
                         f"tasks, 10-50 ms, cells where the expert >= 0.9)", {"mean": mean, **figs},
                         None if mean is None else mean >= goal))
    return out


@cli_main
def main() -> None:
    cfg = tyro.cli(TargetsConfig)
    for line in prediction_targets(cfg) + closed_loop_targets(cfg):
        print(line)


if __name__ == "__main__":
    main()
