"""Checkpoints with provenance: weights and training state beside their config, package versions,
the dataset's fingerprint and split, and the git commit (a ``torch.save`` of plain types and tensors).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import torch

from tawm_data.common.errors import UserError
from tawm_data.common.provenance import git_commit, versions
from tawm_models import fused
from tawm_models.config import arch_from_dict
from tawm_models.device import resolve_device

FORMAT = "tawm-checkpoint/1"
BEST = "best.pt"
"""The trainer's selected checkpoint (lowest held-out validation metric) in a run's checkpoints/."""


def provenance() -> dict:
    """Versions, commit, time, and which LayerNorm+Mish path ran (the two differ in float rounding)."""
    return {"versions": versions(), "git_commit": git_commit(), "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "ln_mish": f"{'fused' if fused.enabled() else 'eager'} ({fused.decided_by()})"}


def save_checkpoint(path: Path, payload: dict) -> Path:
    """Write ``payload`` (with format and provenance) atomically: never a truncated file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, **payload, "provenance": provenance()}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """A checkpoint's dict; a UserError naming the file if it is missing or not a checkpoint."""
    path = Path(path)
    if path.is_dir():
        path = selected_checkpoint(path)
    if not path.is_file():
        raise UserError(f"checkpoint {path} does not exist: train one with python -m tawm_models.train")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises several types for foreign or truncated files
        raise UserError(f"{path} is not a readable tawm checkpoint ({type(err).__name__}); re-train it") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise UserError(f"{path} is not a tawm checkpoint (format {ckpt.get('format') if isinstance(ckpt, dict) else '?'!r}, "
                        f"expected {FORMAT!r})")
    bad = next(_non_finite(ckpt.get("learner", {})), None)
    if bad is not None:  # trained on a damaged store, or diverged: any score or plan would be NaN
        raise UserError(f"{path} holds non-finite weights ({bad}): retrain it (python -m tawm_models.train) "
                        "on a store that verifies")
    return ckpt


def _non_finite(tree: Any, name: str = "learner"):
    """Names of the floating-point tensors in ``tree`` (nested dicts/lists) with NaN or inf."""
    if isinstance(tree, torch.Tensor):
        if tree.is_floating_point() and not bool(torch.isfinite(tree).all()):
            yield name
    elif isinstance(tree, dict):
        for key, value in tree.items():
            yield from _non_finite(value, f"{name}.{key}")
    elif isinstance(tree, list | tuple):
        for i, value in enumerate(tree):
            yield from _non_finite(value, f"{name}[{i}]")


def checkpoint_name(update: int) -> str:
    return f"update_{update:08d}.pt"


def saved_checkpoints(run_dir: Path) -> list[Path]:
    """Every ``update_*.pt`` in ``run_dir/checkpoints`` (or ``run_dir``), oldest first."""
    folder = run_dir / "checkpoints" if (run_dir / "checkpoints").is_dir() else run_dir
    found = sorted(folder.glob("update_*.pt"))
    if not found:
        raise UserError(f"{run_dir} holds no checkpoints (checkpoints/update_*.pt): train with python -m tawm_models.train")
    return found


def latest_checkpoint(run_dir: Path) -> Path:
    """The checkpoint with the most updates in ``run_dir/checkpoints`` (or ``run_dir``)."""
    return saved_checkpoints(run_dir)[-1]


def selected_checkpoint(run_dir: Path) -> Path:
    """A run folder's checkpoint: the trainer's selection (checkpoints/best.pt), else the latest."""
    folder = run_dir / "checkpoints" if (run_dir / "checkpoints").is_dir() else run_dir
    return folder / BEST if (folder / BEST).is_file() else latest_checkpoint(run_dir)


def other_store_note(ckpt: dict, ds: Any, path: str | Path, allow_other_store: bool = False) -> str:
    """"" if checkpoint ``path`` was trained on Dataset ``ds``'s store (fingerprint and h).

    Otherwise a UserError, or with ``allow_other_store`` a note to record beside the score.
    """
    data = ckpt.get("dataset", {})
    h = data.get("physics_dt")
    if data.get("fingerprint") == ds.fingerprint and h is not None and abs(h - ds.physics_dt) <= 1e-12:
        return ""
    trained = f"{data.get('path', '?')} (h = {h * 1000:g} ms, fingerprint {str(data.get('fingerprint'))[:12]})" \
        if h is not None else f"{data.get('path', '?')}"
    here = f"{ds.path} (h = {ds.physics_dt * 1000:g} ms, fingerprint {ds.fingerprint[:12]})"
    if not allow_other_store:
        raise UserError(f"{path} was trained on {trained}, not on {here}: score it on the store it was trained "
                        "on, or pass --allow-other-store (the output then says so)")
    return f"scored on another store than it was trained on: trained on {trained}, scored on {here}"


def load_world_model(path: str | Path, device: str = "auto"):
    """The trained world model of a checkpoint (eval mode) and its metadata; non-TD-MPC2 refused."""
    dev = resolve_device(device)
    ckpt = load_checkpoint(path, map_location=dev)
    return world_model_of(ckpt, path, dev), metadata(ckpt)


def metadata(ckpt: dict) -> dict:
    """A checkpoint without its weights and training state."""
    return {k: v for k, v in ckpt.items() if k not in ("learner", "trainer")}


def world_model_of(ckpt: dict, path: str | Path, dev: torch.device):
    """The world model (eval mode) of a loaded checkpoint dict; a non-TD-MPC2 one is refused."""
    from tawm_models.world_model import WorldModel

    meta = ckpt.get("model", {})
    if "arch" not in meta or "model" not in ckpt.get("learner", {}):
        raise UserError(f"{path} is a {ckpt.get('kind')!r} checkpoint, not a TD-MPC2 world model")
    model = WorldModel(arch_from_dict(meta["arch"]), meta["obs_dim"], meta["action_dim"],
                       meta["time_aware"], meta["train_dt"]).to(dev)
    model.load_state_dict(ckpt["learner"]["model"])
    model.eval()
    return model
