"""Model checkpoints as predictors for ``evaluate.prediction_error``.

TD-MPC2-style latents get a readout to the 18-D frame fitted on the training split (linear ridge
or an MLP residual), reported beside its own errors and a dynamics-only error; a fixed-Δt model
is scored ``direct`` and ``adjusted``. The method is in docs/evaluation.md.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch
from torch import nn

from evaluate.common.metrics import frame_scale
from evaluate.prediction_error.model_base import ModelPredictor
from evaluate.prediction_error.references import Rollout, sequence_rows
from tawm_data.common.errors import UserError
from tawm_data.common.observation import FRAME_DIM
from tawm_data.resampling.resample import Dataset
from tawm_models.loaded import LoadedModel, Period

READOUT_ROWS, READOUT_MAX_STEPS, READOUT_CHECK_EVERY, READOUT_PATIENCE = 20000, 3000, 100, 5
RIDGES = (1e-6, 1e-4, 1e-2)
"""Ridge strengths (× rows) tried by the linear readout; the best on held-out episodes is kept."""


class LatentModelPredictor(ModelPredictor):
    """Open-loop latent rollouts of a TD-MPC2-style world model, read out to frames."""

    def __init__(self, path: Path, model: LoadedModel, readout: str = "linear", anchor: str = "start") -> None:
        if anchor not in ("none", "start"):
            raise UserError(f"unknown --readout-anchor {anchor!r}: use none or start")
        super().__init__(path, model)
        self.readout_kind, self.anchor, self.readout = readout, anchor, None

    # -- readout
    @torch.no_grad()
    def encode(self, obs: np.ndarray) -> torch.Tensor:
        out = [self.model.encode(torch.as_tensor(obs[i : i + 8192], dtype=torch.float32, device=self.device))
               for i in range(0, len(obs), 8192)]
        return torch.cat(out)

    def fit(self, ds: Dataset, train: np.ndarray, ks: list[int]) -> None:
        rng = np.random.default_rng(0)
        fit_eps, check_eps = readout_split(train, rng)
        # the table's units: static dimensions (std 0 here) are neither fitted for nor scored
        scale = torch.as_tensor(frame_scale(ds.frame[np.isin(ds.episode_of_row, train)]), device=self.device)
        sets = []
        for eps in (fit_eps, check_eps):
            rows = np.flatnonzero(np.isin(ds.episode_of_row, eps))
            rows = rng.choice(rows, size=min(READOUT_ROWS, len(rows)), replace=False)
            k = rng.choice(np.asarray(ks), size=len(rows))  # the previous-frame block at the grid's Δt
            sets.append((self.encode(ds.obs_at(rows, k)), torch.as_tensor(ds.frame[rows], dtype=torch.float32, device=self.device)))
        self.readout, self.readout_errors = fit_readout(self.readout_kind, *sets[0], check=sets[1], scale=scale)

    def frames(self, z: torch.Tensor) -> np.ndarray:
        with torch.no_grad():
            return self.readout(z).double().cpu().numpy()

    # -- rollout
    @torch.no_grad()
    def rollout(self, ds: Dataset, start: np.ndarray, period: Period, horizon: int) -> Rollout:
        k = period.k
        rows = sequence_rows(start, k, horizon)
        kk = np.full_like(start, k)
        obs = torch.as_tensor(ds.obs_at(start, kk), dtype=torch.float32, device=self.device)
        pred = self.model.rollout(obs[None], torch.as_tensor(ds.action[rows[:-1]], device=self.device), period,
                                  self.mode)
        z0 = pred.states[0]
        velocity = z0 - self.encode(ds.obs_at(np.maximum(start - k, ds.starts[ds.episode_of_row[start]]), kk))
        # --readout-anchor start: every frame is read relative to the observed start frame
        offset = ds.frame[start].astype(np.float64) - self.frames(z0) if self.anchor == "start" else 0.0
        first = self.frames(z0) + offset
        frames, truth_frames, latent, lat_hold, lat_cv = [first], [first], [], [], []
        for step, z in enumerate(pred.states[1:]):
            truth = self.encode(ds.obs_at(rows[step + 1], kk))
            frames.append(self.frames(z) + offset)
            truth_frames.append(self.frames(truth) + offset)
            for out, guess in ((latent, z), (lat_hold, z0), (lat_cv, z0 + (step + 1) * velocity)):
                out.append(((guess - truth) ** 2).mean(-1).double().cpu().numpy())
        reward = None if pred.reward is None else pred.reward.double().cpu().numpy()
        return Rollout(np.stack(frames), reward, np.stack(latent), readout_truth=np.stack(truth_frames),
                       latent_hold_error=np.stack(lat_hold), latent_cv_error=np.stack(lat_cv))


def readout_split(train: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Training episodes cut into (fit, check): a fifth, at least one, held out for the check.
    With a single training episode both are that episode (the check is then not held out)."""
    train = np.asarray(train)
    if len(train) < 2:
        return train, train
    order = rng.permutation(train)
    n_check = max(1, len(train) // 5)
    return np.sort(order[n_check:]), np.sort(order[:n_check])


class _MLPReadout(nn.Module):
    """The linear readout plus a Mish MLP residual that starts at zero."""

    def __init__(self, latent: int, linear) -> None:
        super().__init__()
        self.linear = linear
        self.net = nn.Sequential(nn.Linear(latent, 256), nn.Mish(), nn.Linear(256, 256), nn.Mish(),
                                 nn.Linear(256, FRAME_DIM))
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.linear(z).float() + self.net(z) * self.scale


def _rmse(readout, z: torch.Tensor, y: torch.Tensor, scale: torch.Tensor) -> float:
    """RMSE in units of ``scale`` over the dimensions whose scale is not 0 (constant ones)."""
    keep = scale > 1e-9
    with torch.no_grad():
        err = (readout(z).double() - y.double())[:, keep] / scale[keep].double()
        return float((err**2).mean().sqrt())


def _ridge(z: torch.Tensor, y: torch.Tensor, ridge: float):
    x = torch.cat([z, torch.ones_like(z[:, :1])], 1).double()
    w = torch.linalg.solve(x.T @ x + ridge * len(x) * torch.eye(x.shape[1], dtype=x.dtype, device=x.device),
                           x.T @ y.double())
    return lambda q: torch.cat([q, torch.ones_like(q[:, :1])], 1).double() @ w


def fit_readout(kind: str, z: torch.Tensor, y: torch.Tensor, check: tuple | None = None,
                scale: torch.Tensor | None = None):
    """A frozen map latent -> frame fitted on (z, y): ``linear`` (ridge) or ``mlp``.

    ``check`` = held-out (z, y) picks the ridge and stops the MLP; then returns (readout,
    {"train": rmse, "heldout": rmse}) in units of ``scale``, else the readout alone.
    """
    if kind not in ("linear", "mlp"):
        raise UserError(f"unknown --readout {kind!r}: use linear or mlp")
    checked = check is not None
    zc, yc = check if checked else (z, y)
    scale = y.std(0) if scale is None else scale
    fits = [_ridge(z, y, r) for r in RIDGES]
    best = min(fits, key=lambda f: _rmse(f, zc, yc, scale)) if checked else _ridge(z, y, 1e-4)
    if kind == "mlp":
        best = _fit_mlp(z, y, zc, yc, scale, best)
    if not checked:
        return best
    return best, {"train": _rmse(best, z, y, scale), "heldout": _rmse(best, zc, yc, scale)}


def _fit_mlp(z, y, zc, yc, scale, linear) -> nn.Module:
    """Adam on the residual MLP until the check error has not improved for READOUT_PATIENCE checks."""
    gen = torch.Generator(device="cpu").manual_seed(0)
    net = _MLPReadout(z.shape[1], linear).to(z.device)
    net.scale = scale.float().clamp_min(1e-6)  # output scale of the residual; constant dims get ~0
    keep = scale > 1e-9  # constant dimensions are left to the linear map
    opt = torch.optim.Adam(net.net.parameters(), lr=1e-3)
    best_err, best_state, since = _rmse(net, zc, yc, scale), copy.deepcopy(net.net.state_dict()), 0
    for step in range(1, READOUT_MAX_STEPS + 1):
        idx = torch.randint(len(z), (512,), generator=gen).to(z.device)
        loss = ((((net(z[idx]) - y[idx]) / net.scale)[:, keep]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % READOUT_CHECK_EVERY == 0:
            err, since = _rmse(net, zc, yc, scale), since + 1
            if err < best_err:
                best_err, best_state, since = err, copy.deepcopy(net.net.state_dict()), 0
            elif since >= READOUT_PATIENCE:
                break
    net.net.load_state_dict(best_state)
    net.eval().requires_grad_(False)
    return net


def load_models(paths: list[Path], ds: Dataset, device: str, readout: str = "linear",
                allow_other_store: bool = False, adjust: str = "round", anchor: str = "start") -> list:
    """Predictors for the given checkpoints; refuses other tasks or layouts, and other stores unless allowed."""
    if not paths:
        return []
    from evaluate.prediction_error.decoding import DecodingPredictor
    from tawm_models.loaded import load

    out = []
    for path in paths:
        model = load(path, device, adjust)
        store_note = check_store(model.info, ds, path, allow_other_store)
        if model.latent:
            pred = LatentModelPredictor(Path(path), model, readout, anchor)
        else:  # its rollout predicts observations: no readout
            pred = DecodingPredictor(Path(path), model)
        pred.store_note = store_note
        out.append(pred)
    names = [p.name for p in out]
    for i, p in enumerate(out):
        if names.count(p.name) > 1:
            p.name = f"{p.name}#{i}"
    return out


def check_store(info: dict, ds: Dataset, path: Path, allow_other_store: bool) -> str:
    """Refuses a checkpoint of another task, layout or episode count; returns its store note."""
    from tawm_models.checkpoint import other_store_note

    data, meta = info["dataset"], info["model"]
    if data["task"] != ds.task or meta["obs_dim"] != ds.obs_dim or meta["action_dim"] != ds.action_dim:
        raise UserError(f"{path} was trained on {data['task']} (obs {meta['obs_dim']}-D), the store holds "
                        f"{ds.task} (obs {ds.obs_dim}-D): evaluate it on a store of its own task")
    store_note = other_store_note(info, ds, path, allow_other_store)
    if data["n_episodes"] > ds.n_episodes or max(data["split"]["test"], default=-1) >= ds.n_episodes:
        raise UserError(f"{path} was split on a store with {data['n_episodes']} episodes; {ds.path} has "
                        f"{ds.n_episodes}: evaluate it on the store it was trained from ({data['path']})")
    return store_note
