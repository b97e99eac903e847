"""The TAWM authors' own MTS3-MPPI planner (edm-wang/TAWM ``MTS3/eval_mts3_multidt.py``), by name.

MTS3 runs on the episode's whole history, one entry per env step; a planning step applies it
⌈Δt/Δt_train⌉ times, each prediction fed back as an observed input; reward and value are a
fixed-Δt TD-MPC2 model's. A sample's "latent" is its rollout so far: [o_cur, (o, a) per step].
"""

from __future__ import annotations

from pathlib import Path

import torch

from tawm_models.loaded.periods import adjusted_steps
from tawm_models.mts3.learner import Mts3Learner
from tawm_models.mts3.planning import LatentHeads
from tawm_models.planner_models import WorldModelPlanning


class Mts3AuthorsPlanning(LatentHeads):
    """MTS3 dynamics on the whole history with predictions fed back, as the authors' script."""

    time_aware = False

    def __init__(self, learner: Mts3Learner, latent: WorldModelPlanning, n_envs: int = 1) -> None:
        if learner.train_dt is None:
            raise ValueError("the MTS3 learner has no training Δt (train it with python -m tawm_models.train)")
        self.mts3, self.latent, self.n_envs = learner.model.eval(), latent, n_envs
        self.train_dt, self.window = float(learner.train_dt), learner.cfg.window
        self.obs_dim, self.action_dim = learner.obs_dim, latent.action_dim
        self.discount, self.discount_at = latent.discount, latent.discount_at
        self.fine_steps = 0
        self.reset()

    def reset(self, envs=None) -> None:
        ids = range(self.n_envs) if envs is None else [int(e) for e in torch.as_tensor(envs).reshape(-1)]
        if envs is None:
            self._obs: list[list[torch.Tensor]] = [[] for _ in range(self.n_envs)]
            self._act: list[list[torch.Tensor]] = [[] for _ in range(self.n_envs)]
        for e in ids:
            self._obs[e], self._act[e] = [], []

    def steps_per(self, dt: float) -> int:
        """MTS3 applications per planning step of ``dt``: ⌈Δt/Δt_train⌉ (the authors')."""
        return adjusted_steps(dt, self.train_dt, "ceil")

    def warm_up(self, observations: list[list], actions: list[list]) -> None:
        """Start each environment's history with its warm-up (obs o_0..o_W before, actions a_0..a_{W-1})."""
        for e in range(self.n_envs):
            self._obs[e] = [torch.as_tensor(o, dtype=torch.float32) for o in observations[e][:-1]]
            self._act[e] = [torch.as_tensor(a, dtype=torch.float32) for a in actions[e]]

    def commit(self, action: torch.Tensor, dt: float) -> None:
        """The action each environment held for this step: one history entry, whatever dt."""
        for e in range(self.n_envs):
            self._act[e].append(action[e].detach().to(torch.float32).cpu())

    @torch.no_grad()
    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """Append the observations to the histories; the packed rollouts start as o_cur."""
        for e in range(self.n_envs):
            o = obs[e].detach().to(torch.float32).cpu()
            if len(self._obs[e]) == len(self._act[e]) + 1:  # encoded again before a commit: same instant
                self._obs[e][-1] = o
            else:
                self._obs[e].append(o)
        return obs.to(torch.float32)

    @torch.no_grad()
    def dynamics(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        """(E, N, ·) rollouts after ⌈dt/Δt_train⌉ applications of MTS3 with ``a`` held."""
        E, N = z.shape[:2]
        model, dev, D, A = self.mts3, self.mts3.obs_mean.device, self.obs_dim, self.action_dim
        hist_obs = torch.stack([torch.stack(h) for h in self._obs]).to(dev)  # (E, T+1, D)
        hist_act = torch.stack([torch.stack(h) if h else torch.zeros(0, A) for h in self._act]).to(dev)  # (E, T, A)
        roll = z[..., D:].reshape(E, N, -1, D + A)
        for _ in range(self.steps_per(dt)):
            obs = torch.cat([hist_obs[:, None].expand(E, N, *hist_obs.shape[1:]), roll[..., :D]], dim=2)
            act = torch.cat([hist_act[:, None].expand(E, N, *hist_act.shape[1:]), roll[..., D:],
                             a[:, :, None].to(dev)], dim=2)
            T = obs.shape[2]
            out = model(model.normalise(obs.reshape(E * N, T, D).transpose(0, 1)), act.reshape(E * N, T, A).transpose(0, 1),
                        torch.ones(T, E * N, dtype=torch.bool, device=dev))
            nxt, _ = model.denormalise(out.mean[-1], out.var[-1])
            roll = torch.cat([roll, torch.cat([nxt.reshape(E, N, D), a.to(dev)], dim=-1)[:, :, None]], dim=2)
            self.fine_steps += 1
        return torch.cat([roll[:, :, -1, :D], roll.reshape(E, N, -1)], dim=-1)


def load_mts3_authors_planning(mts3_path: str | Path, latent_path: str | Path, n_envs: int = 1,
                               device: str = "auto") -> tuple[Mts3AuthorsPlanning, dict]:
    """The authors' MTS3-MPPI planner from an MTS3 and a fixed-Δt TD-MPC2 checkpoint."""
    from tawm_data.common.errors import UserError
    from tawm_models.mts3.planning import load_pair

    learner, latent, info = load_pair(mts3_path, latent_path, device)
    if latent.time_aware:
        raise UserError(f"the authors' MTS3 protocol plans with a fixed-Δt TD-MPC2 model; {latent_path} is "
                        "time-aware: pass a python -m tawm_models.train --model fixed run")
    return Mts3AuthorsPlanning(learner, latent, n_envs), info
