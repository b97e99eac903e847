"""``python -m tawm_models.train``: train a world model offline from a tawm store.

Writes ``config.json``, ``metrics.csv`` (update, split, wall_s, metric, value) and
``checkpoints/update_NNNNNNNN.pt`` (tawm_models.checkpoint) to the run folder (``--out``).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import tyro
from tqdm import tqdm

from tawm_data.common.errors import UserError, cli_main, on_interrupt
from tawm_data.common.paths import check_writable
from tawm_data.common.units import format_ms
from tawm_data.resampling.resample import Dataset
from tawm_data.resampling.sampling import DtSampler, SequenceSampler
from tawm_models.checkpoint import (
    BEST,
    checkpoint_name,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from tawm_models.config import RUNTIME_KEYS, TrainConfig, config_dict
from tawm_models.device import resolve_device
from tawm_models.presets import apply_config, check_store, given_flags
from tawm_models.registry import learner_class

CSV_FIELDS = ("update", "split", "wall_s", "metric", "value")


# -- checks and construction (nothing is written here)
def validate(cfg: TrainConfig) -> None:
    """Every check that needs no data: raises a one-line UserError."""
    for name in ("updates", "batch_size", "log_every", "checkpoint_every"):
        if getattr(cfg, name) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be at least 1 (got {getattr(cfg, name)})")
    if cfg.val_batches < 0 or cfg.threads < 0:
        raise UserError("--val-batches and --threads must be >= 0")
    if cfg.resume and cfg.overwrite:
        raise UserError("--resume and --overwrite contradict each other: pick one")
    d = cfg.dt
    if not 0 < d.low <= d.high:
        raise UserError(f"--dt.low/--dt.high must satisfy 0 < low <= high (got {format_ms(d.low)}, {format_ms(d.high)})")
    if d.fixed <= 0 or not d.choices or min(d.choices) <= 0:
        raise UserError("--dt.fixed and every --dt.choices value must be positive")
    if len(d.curriculum_updates) != len(d.curriculum_high) or sorted(d.curriculum_updates) != list(d.curriculum_updates) \
            or any(u < 1 for u in d.curriculum_updates):
        raise UserError("--dt.curriculum-updates must be increasing positive counts, one per --dt.curriculum-high value")
    learner_class(cfg.model)
    resolve_device(cfg.device)
    check_writable(cfg.out_path(), "--out")
    if not cfg.store_path().exists():
        raise UserError(f"store {cfg.store_path()} does not exist: record the default dataset with "
                        "python -m tawm_data.collect (writes data/<task>.zarr), or pass --store PATH")


def dt_stages(cfg: TrainConfig, time_aware: bool) -> list[tuple[int, DtSampler]]:
    """(first update, Δt distribution) of each training stage (one stage unless curriculum)."""
    d = cfg.dt
    if not time_aware:
        return [(0, DtSampler.fixed(d.fixed, per=d.per))]
    if d.sampler == "curriculum":
        highs = [min(h, d.high) for h in d.curriculum_high] + [d.high]
        return [(u, DtSampler.loguniform(d.low, h, per=d.per)) for u, h in zip([0, *d.curriculum_updates], highs, strict=True)]
    make = {"loguniform": lambda: DtSampler.loguniform(d.low, d.high, per=d.per),
            "uniform": lambda: DtSampler.uniform(d.low, d.high, per=d.per),
            "choice": lambda: DtSampler.choice(list(d.choices), per=d.per)}
    return [(0, make[d.sampler]())]


def training_subset(ds: Dataset, train: np.ndarray, n: int | None, seed: int) -> np.ndarray:
    """``n`` training episodes stratified by behaviour kind, extending smaller counts (None: all)."""
    if n is None:
        return train
    if not 1 <= n <= len(train):
        raise UserError(f"--train-episodes {n} is outside [1, {len(train)}] (the training split's size)")
    kinds = ds.kinds()[train]
    rng = np.random.default_rng(_seed(seed, 2000))
    order = {k: rng.permutation(train[kinds == k]) for k in sorted(set(kinds))}
    quota = {k: n * len(v) / len(train) for k, v in order.items()}
    take = {k: int(np.floor(q)) for k, q in quota.items()}
    for k in sorted(quota, key=lambda k: take[k] - quota[k])[: n - sum(take.values())]:  # largest remainders
        take[k] += 1
    return np.sort(np.concatenate([order[k][: take[k]] for k in order]))


def _check_dt_range(ds: Dataset, sampler: SequenceSampler) -> None:
    """Refuse a Δt range reaching past the store's longest hold (every draw there would snap to one Δt)."""
    dt, top = sampler.dt, ds.max_k * ds.physics_dt
    if dt.kind != "choice" and dt.high > top * (1 + 1e-9):
        raise UserError(f"--dt.high {format_ms(dt.high)} is beyond the data: the holds in {ds.path} last at most "
                        f"{format_ms(top)}; lower --dt.high to {format_ms(top)} or record with a longer --max-hold")


def _seed(base: int, stream: int) -> int:
    return int(np.random.SeedSequence([base, stream]).generate_state(1)[0])


class Run:
    """One training run: dataset, split, learner, samplers and the fixed validation batches."""

    def __init__(self, cfg: TrainConfig) -> None:
        cfg = apply_config(cfg)
        validate(cfg)
        self.cfg, self.device = cfg, resolve_device(cfg.device)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.ds = Dataset.load(cfg.store_path())
        self.split = self.ds.split(cfg.split_fractions, cfg.split_seed, every_kind=cfg.every_kind,
                                   min_val=cfg.min_val_episodes if cfg.val_batches else 0)
        if len(self.split.train) == 0 or (cfg.val_batches and len(self.split.val) == 0):
            raise UserError(f"{self.ds.path} has {self.ds.n_episodes} episode(s): too few to split into train and "
                            "validation; record more with python -m tawm_data.collect --episodes N")
        self.train_episodes = training_subset(self.ds, self.split.train, cfg.train_episodes, cfg.split_seed)
        torch.manual_seed(cfg.seed)
        self.learner = learner_class(cfg.model).from_train_config(cfg.model, cfg, self.ds.obs_dim, self.ds.action_dim,
                                                                   self.device)
        if hasattr(self.learner, "fit_to_data"):  # e.g. MTS3: normalisation from the training split
            self.learner.fit_to_data(self.ds, self.split)
        self.stages = dt_stages(cfg, self.learner.time_aware)
        self.samplers = [SequenceSampler(self.ds, self.train_episodes, self.learner.horizon, dt, cfg.batch_size,
                                         seed=_seed(cfg.seed, i)) for i, (_, dt) in enumerate(self.stages)]
        check_store(cfg, self.samplers[-1].available, self.ds.physics_dt, self.learner.horizon, self.ds.path)
        _check_dt_range(self.ds, self.samplers[-1])
        # the model loss is scored on every exact sequence of the held-out episodes, whatever their period
        last = self.stages[-1][1]
        scored = replace(last, per="sample") if last.per == "period" else last
        val = SequenceSampler(self.ds, self.split.val, self.learner.horizon, scored, cfg.batch_size,
                              seed=_seed(cfg.seed, 1000)) if cfg.val_batches else None
        self.val_batches = [val.sample() for _ in range(cfg.val_batches)] if val else []

    def sampler_at(self, update: int) -> SequenceSampler:
        index = max(i for i, (start, _) in enumerate(self.stages) if start <= update)
        return self.samplers[index]

    def validate_losses(self) -> dict[str, float]:
        """Mean losses over the fixed validation batches."""
        if not self.val_batches:
            return {}
        rows = [self.learner.evaluate(b) for b in self.val_batches]
        return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}

    def dataset_info(self) -> dict:
        ds = self.ds
        return {"path": str(ds.path), "task": ds.task, "physics_dt": ds.physics_dt, "fingerprint": ds.fingerprint,
                "n_episodes": ds.n_episodes, "trained_on": [int(e) for e in self.train_episodes],
                "split": {k: [int(e) for e in getattr(self.split, k)] for k in ("train", "val", "test")}}

    def model_info(self) -> dict:
        model = getattr(self.learner, "model", None)
        info = {"time_aware": self.learner.time_aware, "obs_dim": self.ds.obs_dim, "action_dim": self.ds.action_dim,
                "dt_train": [[start, dt.describe()] for start, dt in self.stages]}
        if hasattr(self.learner, "model_info"):
            info.update(self.learner.model_info())
        elif model is not None and hasattr(model, "cfg"):
            info.update(arch=config_dict(model.cfg), train_dt=model.train_dt, params=model.total_params)
        return info


# -- the run folder
def _identity(cfg_dict: dict) -> dict:
    # runs of other models ignore the mts3 options (and were stored before they existed)
    skip = RUNTIME_KEYS + (() if cfg_dict.get("model") == "mts3" else ("mts3",))
    return {k: v for k, v in cfg_dict.items() if k not in skip}


def prepare_out(cfg: TrainConfig) -> Path | None:
    """Check the run folder; the checkpoint to resume from, if any. Writes nothing."""
    out = cfg.out_path()
    check_writable(out, "--out")  # a file named by --out is not a run folder to resume or replace
    if not out.exists():
        if cfg.resume:
            raise UserError(f"--resume: {out} does not exist; start the run without --resume")
        return None
    if cfg.overwrite:
        return None
    if not cfg.resume:
        raise UserError(f"{out} exists: pass --resume to continue that run or --overwrite to replace it")
    stored = json.loads((out / "config.json").read_text()) if (out / "config.json").exists() else {}
    mine = _identity(config_dict(cfg))
    diff = sorted(k for k in mine if _identity(stored).get(k) != mine[k])
    if diff:
        raise UserError(f"{out} was trained with other arguments ({', '.join(diff)}); --resume needs the same ones")
    if not any((out / "checkpoints").glob("update_*.pt")):
        return None  # stopped before its first checkpoint: nothing to keep, start it again
    return latest_checkpoint(out)


class MetricsLog:
    """Tidy CSV rows (update, split, wall_s, metric, value), appended and flushed per write."""

    def __init__(self, path: Path, keep_until: int | None) -> None:
        self.path = path
        if keep_until is not None and path.exists():  # resumed: drop rows after the checkpoint
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["update"]) <= keep_until]
            self._write(rows, "w")
        elif keep_until is None:
            self._write([], "w")

    def _write(self, rows: list[dict], mode: str) -> None:
        with self.path.open(mode, newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
            if mode == "w":
                writer.writeheader()
            writer.writerows(rows)

    def add(self, update: int, split: str, wall: float, metrics: dict[str, float]) -> None:
        self._write([{"update": update, "split": split, "wall_s": f"{wall:.3f}", "metric": k, "value": repr(float(v))}
                     for k, v in metrics.items()], "a")


# -- training
def _rng_state(run: Run) -> dict:
    return {"torch": torch.get_rng_state(), "samplers": [s.rng.bit_generator.state for s in run.samplers]}


def _restore_rng(run: Run, state: dict) -> None:
    torch.set_rng_state(state["torch"])
    for sampler, s in zip(run.samplers, state["samplers"], strict=True):
        sampler.rng.bit_generator.state = s


def _check_same_store(ckpt: dict, ds: Dataset, out: Path) -> None:
    """Refuse a store recorded again since the run began: training would go on under the old split."""
    trained = ckpt.get("dataset", {}).get("fingerprint")
    if trained != ds.fingerprint:
        raise UserError(f"{out} was trained on another recording of {ds.path} (fingerprint {str(trained)[:12]}, now "
                        f"{ds.fingerprint[:12]}); --resume needs the same store: pass --overwrite to train it again")


def train(cfg: TrainConfig) -> dict:
    """Run (or resume) training; returns the final training-window and validation metrics."""
    cfg = apply_config(cfg)
    resume_from = prepare_out(cfg)
    run = Run(cfg)
    out = cfg.out_path()
    start, wall, window, val, best = 0, 0.0, {}, {}, None
    if resume_from is not None:
        ckpt = load_checkpoint(resume_from, map_location=run.device)
        _check_same_store(ckpt, run.ds, out)
        run.learner.load_state_dict(ckpt["learner"])
        _restore_rng(run, ckpt["trainer"]["rng"])
        start, wall, window = ckpt["update"], ckpt["trainer"]["wall_s"], ckpt["trainer"]["window"]
        val, best = ckpt["trainer"]["val"], ckpt["trainer"].get("best")
    elif run.val_batches:
        val = run.validate_losses()
    select = selection_metric(cfg, run, val)
    if resume_from is None and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config_dict(cfg), indent=2) + "\n")
    log = MetricsLog(out / "metrics.csv", start if resume_from is not None else None)
    if resume_from is None and run.val_batches:
        log.add(0, "val", 0.0, val)
    first_val = dict(val)
    bar = tqdm(total=cfg.updates, initial=start, disable=not cfg.progress, dynamic_ncols=True,
               desc=f"{cfg.model} {run.ds.task}")
    for update in range(start, cfg.updates):
        t0 = time.perf_counter()
        batch = run.sampler_at(update).sample()
        metrics = run.learner.update(batch)
        metrics["dt_ms"] = float(batch.dt.mean()) * 1e3
        wall += time.perf_counter() - t0
        for k, v in metrics.items():
            window[k] = window.get(k, 0.0) + v
        window["_n"] = window.get("_n", 0.0) + 1
        done = update + 1
        if done % cfg.log_every == 0 or done == cfg.updates:
            n = window.pop("_n")
            means = {k: v / n for k, v in window.items()}
            log.add(done, "train", wall, means)
            shown = {"cons": "consistency", "rew": "reward", "nll": "loss"}  # whichever the learner logs
            bar.set_postfix({s: f"{means[k]:.4g}" for s, k in shown.items() if k in means})
            window = {}
        if done % cfg.checkpoint_every == 0 or done == cfg.updates:
            val = run.validate_losses()
            if val:
                log.add(done, "val", wall, val)
            if select and (best is None or val[select] < best["value"]):
                best = {"update": done, "metric": select, "value": val[select]}
            _save(run, out, done, wall, window, val, best)
        bar.update(1)
    bar.close()
    ms = 1e3 * wall / max(cfg.updates, 1)  # wall is cumulative across resumes
    print(summary_line(cfg, run, first_val, val, ms, out, best))
    return {"val": val, "first_val": first_val, "ms_per_update": ms, "out": out, "best": best}


def selection_metric(cfg: TrainConfig, run: Run, val: dict) -> str | None:
    """The validation metric that selects checkpoints/best.pt (None without validation)."""
    if not run.val_batches:
        return None
    name = cfg.select_by if cfg.select_by != "auto" else getattr(run.learner, "selection_metric", "total")
    if val and name not in val:
        raise UserError(f"--select-by {name!r} is not a validation metric of --model {cfg.model}; "
                        f"use auto or one of {', '.join(sorted(val))}")
    return name


def _save(run: Run, out: Path, done: int, wall: float, window: dict, val: dict, best: dict | None) -> None:
    path = save_checkpoint(out / "checkpoints" / checkpoint_name(done), {
        "kind": run.cfg.model, "update": done, "config": config_dict(run.cfg), "model": run.model_info(),
        "dataset": run.dataset_info(), "learner": run.learner.state_dict(),
        "trainer": {"rng": _rng_state(run), "wall_s": wall, "window": dict(window), "val": val, "best": best},
    })
    if best is not None and best["update"] == done:  # the selected checkpoint, replaced atomically
        tmp = path.with_name(BEST + ".tmp")
        shutil.copyfile(path, tmp)
        os.replace(tmp, path.with_name(BEST))


def summary_line(cfg: TrainConfig, run: Run, first: dict, last: dict, ms: float, out: Path,
                 best: dict | None = None) -> str:
    def change(key: str) -> str:
        return f"{key} {first[key]:.4g} -> {last[key]:.4g}" if key in first and key in last else ""
    parts = [p for p in map(change, ("consistency", "reward", "nll_open_loop", "rmse_open_loop")) if p]
    val = f"; held-out {', '.join(parts)}" if parts else ""
    chosen = (f"; selected update {best['update']} (held-out {best['metric']} {best['value']:.4g}) as "
              f"checkpoints/{BEST}" if best else "")
    return (f"trained {cfg.model} on {run.ds.task} ({run.stages[-1][1].describe()}) to {cfg.updates} updates "
            f"at {ms:.0f} ms/update{val}{chosen}; run in {out}")


def kept_line(cfg: TrainConfig) -> str:
    """What an interrupted run leaves and how to continue it."""
    out = cfg.out_path()
    saved = sorted((out / "checkpoints").glob("update_*.pt")) if (out / "checkpoints").is_dir() else []
    if not saved:
        return f"no checkpoint was saved in {out} yet; rerun the same command (with --resume if {out} exists) to start again"
    return (f"kept {out} with its checkpoints up to update {int(saved[-1].stem.split('_')[1])}; "
            "rerun the same command with --resume to continue from there")


@cli_main
def main() -> None:
    cfg = tyro.cli(TrainConfig)
    with on_interrupt(lambda: kept_line(cfg)):
        train(apply_config(cfg, given_flags(sys.argv[1:])))  # options named on the line may not contradict --config


if __name__ == "__main__":
    main()
