"""What a checkpoint is, from its metadata alone (no network is built): for planning layouts
that must not run torch before their workers fork."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tawm_data.common.units import format_ms


@dataclass(frozen=True)
class Description:
    """A checkpoint file's kind, name and Δt, without its weights."""

    file: Path
    kind: str
    label: str
    """The default name of its runs: tawm-<integrator>, fixed-<Δt>, mts3-H<window>."""
    task: str
    train_dt: float | None
    dt_range: tuple[float, float]
    physics_dt: float | None
    obs_dim: int | None
    action_dim: int | None
    plans_alone: bool
    """Whether it has reward, value and policy heads (else it plans beside a model that has)."""
    window: int = 0


def describe(path: str | Path) -> Description:
    """The :class:`Description` of a checkpoint file or run folder (its selected checkpoint)."""
    from tawm_models.checkpoint import load_checkpoint, selected_checkpoint

    path = Path(path)
    file = selected_checkpoint(path) if path.is_dir() else path
    ckpt = load_checkpoint(file)
    meta, data = ckpt.get("model", {}), ckpt.get("dataset", {})
    common = dict(file=file, kind=str(ckpt.get("kind")), task=str(data.get("task")), physics_dt=data.get("physics_dt"),
                  obs_dim=meta.get("obs_dim"), action_dim=meta.get("action_dim"))
    if "arch" not in meta:
        train_dt = float(meta["train_dt"]) if meta.get("train_dt") is not None else None
        window = int(meta.get("window", 0))
        return Description(**common, label=f"{ckpt.get('kind')}-H{window}", train_dt=train_dt,
                           dt_range=(train_dt, train_dt), plans_alone=False, window=window)
    if meta["time_aware"]:
        dt_cfg = ckpt.get("config", {}).get("dt", {})
        return Description(**common, label=f"tawm-{meta['arch'].get('integrator', 'euler')}", train_dt=None,
                           dt_range=(float(dt_cfg.get("low", 0.001)), float(dt_cfg.get("high", 0.05))), plans_alone=True)
    train_dt = float(meta["train_dt"])
    return Description(**common, label=f"fixed-{format_ms(train_dt)}", train_dt=train_dt, dt_range=(train_dt, train_dt),
                       plans_alone=True)
