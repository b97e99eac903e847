"""MTS3 as the dynamics of the MPPI planner, with a TD-MPC2 model's reward, value and policy.

The TAWM paper's Appendix D. :class:`Mts3Planning` keeps each environment's history: call
``commit(action, dt)`` after each env step and ``reset(envs)`` at an episode's start (docs/mts3.md).
"""

from __future__ import annotations

from pathlib import Path

import torch

from tawm_data.common.observation import FRAME, GOAL
from tawm_models.mts3 import gaussian as g
from tawm_models.mts3.gaussian import Belief
from tawm_models.mts3.learner import Mts3Learner
from tawm_models.planner_models import WorldModelPlanning, adjusted_steps


class LatentHeads:
    """Reward, value and policy of the TD-MPC2 model ``self.latent`` on a packed state's observation."""

    def predicted_obs(self, z: torch.Tensor) -> torch.Tensor:
        """The observation that reward, value and policy see: (..., obs_dim)."""
        return z[..., : self.obs_dim]

    def reward(self, z: torch.Tensor, a: torch.Tensor, dt: float, next_z: torch.Tensor | None = None) -> torch.Tensor:
        # A next-latent reward head reads the TD-MPC2 latent of MTS3's predicted next observation.
        nz = None if next_z is None else self.latent.encode(self.predicted_obs(next_z))
        return self.latent.reward(self.latent.encode(self.predicted_obs(z)), a, dt, nz)

    def value(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        return self.latent.value(self.latent.encode(self.predicted_obs(z)), a, dt)

    def value_heads(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        return self.latent.value_heads(self.latent.encode(self.predicted_obs(z)), a, dt)

    def policy(self, z: torch.Tensor, dt: float, generator: torch.Generator | None) -> tuple[torch.Tensor, torch.Tensor]:
        return self.latent.policy(self.latent.encode(self.predicted_obs(z)), dt, generator)


class Mts3Planning(LatentHeads):
    """MTS3 dynamics beside a TD-MPC2 latent model's reward, value and policy, for MPPI."""

    time_aware = False  # one step length: MPPI plans at the control period

    def __init__(self, learner: Mts3Learner, latent: WorldModelPlanning, n_envs: int = 1,
                 history_windows: int = 2) -> None:
        if learner.train_dt is None:
            raise ValueError("the MTS3 learner has no training Δt (train it with python -m tawm_models.train)")
        self.mts3, self.latent, self.n_envs = learner.model.eval(), latent, n_envs
        self.train_dt, self.window = float(learner.train_dt), learner.cfg.window
        self.m, self.obs_dim = learner.cfg.latent_obs_dim, learner.obs_dim
        self.action_dim, self.discount = latent.action_dim, latent.discount
        self.discount_at = latent.discount_at  # the TD-MPC2 value's discount per planning step
        self.history_windows = history_windows
        self.fine_steps = 0  # MTS3 applications made by dynamics() so far (for tests and costs)
        self.reset()

    # -- history
    def reset(self, envs: list[int] | torch.Tensor | None = None) -> None:
        """Forget the history of ``envs`` (all when None): a new episode starts there."""
        ids = range(self.n_envs) if envs is None else [int(e) for e in torch.as_tensor(envs).reshape(-1)]
        if envs is None:
            self._obs: list[list[torch.Tensor]] = [[] for _ in range(self.n_envs)]
            self._valid: list[list[bool]] = [[] for _ in range(self.n_envs)]
            self._act: list[list[torch.Tensor]] = [[] for _ in range(self.n_envs)]
        for e in ids:
            self._obs[e], self._valid[e], self._act[e] = [], [], []

    def steps_per(self, dt: float) -> int:
        """MTS3 applications per control or planning step of ``dt`` (Appendix D)."""
        return adjusted_steps(dt, self.train_dt)

    def commit(self, action: torch.Tensor, dt: float) -> None:
        """Record the actions (E, A) just applied for ``dt``: m fine steps of MTS3's history."""
        n = self.steps_per(dt)
        for e in range(self.n_envs):
            if len(self._obs[e]) != len(self._act[e]) + 1:
                raise RuntimeError("commit() follows encode(): call encode(obs) (MPPI.plan does) before each commit")
            a = action[e].detach().to(torch.float32).cpu()
            self._act[e] += [a] * n
            self._obs[e] += [torch.zeros(self.obs_dim)] * (n - 1)
            self._valid[e] += [False] * (n - 1)

    def _observe(self, e: int, obs: torch.Tensor) -> None:
        if len(self._obs[e]) == len(self._act[e]) + 1:  # encoded again before a commit: same instant
            self._obs[e][-1] = obs
            return
        self._obs[e].append(obs)
        self._valid[e].append(True)
        keep = (self.history_windows + 1) * self.window
        while len(self._obs[e]) > keep:  # drop whole windows so that the window phase is kept
            w = self.window
            self._obs[e], self._valid[e], self._act[e] = self._obs[e][w:], self._valid[e][w:], self._act[e][w:]

    # -- packing
    def _pack(self, obs: torch.Tensor, worker: Belief, task: Belief, phase: torch.Tensor) -> torch.Tensor:
        return torch.cat([obs, *worker, *task, phase[..., None]], dim=-1)

    def _unpack(self, z: torch.Tensor) -> tuple[torch.Tensor, Belief, Belief, torch.Tensor]:
        d, m = self.obs_dim, self.m
        sizes = [d, 2 * m, m, m, m, 2 * m, m, m, m, 1]
        p = torch.split(z, sizes, dim=-1)
        return p[0], Belief(*p[1:5]), Belief(*p[5:9]), p[9][..., 0]

    @torch.no_grad()
    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """Append ``obs`` (E, obs_dim) to the histories and filter them: (E, packed) beliefs at now."""
        if obs.shape[0] != self.n_envs:
            raise ValueError(f"the adapter was built for {self.n_envs} environments, got {obs.shape[0]} observations")
        model, dev = self.mts3, self.mts3.obs_mean.device
        out = []
        for e in range(self.n_envs):
            self._observe(e, obs[e].detach().to(torch.float32).cpu())
            t = len(self._obs[e]) - 1
            pad = self.window - 1 - t % self.window  # unseen rest of the current window (masked)
            seen = torch.stack(self._obs[e] + [torch.zeros(self.obs_dim)] * pad)[:, None].to(dev)  # (T, 1, D)
            held = self._act[e][-1] if self._act[e] else torch.zeros(self.action_dim)  # a_t: not chosen yet
            act = torch.stack(self._act[e] + [held] * (pad + 1))[:, None].to(dev)  # held to the window's end
            valid = torch.tensor(self._valid[e] + [False] * pad, device=dev)[:, None]
            res = model(model.normalise(seen), act, valid)
            worker = Belief(*(x[t] for x in res.worker_post))  # z_t⁺, conditioned on o_t
            task = Belief(*(x[-1] for x in res.task_post))  # l_k⁺ on window k's observations so far
            phase = torch.full((1,), float(t % self.window), device=dev)
            out.append(self._pack(obs[e : e + 1].to(dev, torch.float32), worker, task, phase))
        return torch.cat(out)

    # -- the planner's protocol
    @torch.no_grad()
    def dynamics(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        """Beliefs after holding ``a`` for dt: MTS3's prior steps, round(dt/Δt_train) of them."""
        model, H = self.mts3, self.window
        lead = z.shape[:-1]
        obs, worker, task, phase = self._unpack(z.reshape(-1, z.shape[-1]))
        a = a.reshape(-1, a.shape[-1]).to(z.dtype)
        a_ops, c_ops, x_ops, y_ops = (t.operators() for t in (model.A, model.C, model.X, model.Y))
        q_noise, s_noise, control = model.Q(), model.S(), model.control(a)
        # abstract action of a window entered during the plan: a held over the whole window
        tau = (torch.arange(H, device=z.device, dtype=z.dtype) / H)[:, None, None].expand(H, len(a), 1)
        alpha = g.diagonal(*g.bayesian_aggregation(*model.abs_act_encoder(
            torch.cat([a.expand(H, *a.shape), tau], dim=-1))))
        for _ in range(self.steps_per(dt)):
            pred = g.linear_transform(a_ops, worker) + g.linear_transform(c_ops, task) + q_noise
            worker = Belief(pred.mean + control, pred.cu, pred.cl, pred.cs)
            phase = phase + 1
            cross = phase >= H - 0.5
            nxt = g.linear_transform(x_ops, task) + g.linear_transform(y_ops, alpha) + s_noise
            task, phase = g.select(cross, nxt, task), torch.where(cross, torch.zeros_like(phase), phase)
            self.fine_steps += 1
        mean, _ = model.denormalise(*model.decoder(worker))
        frame = mean[:, FRAME]
        obs = torch.cat([frame, obs[:, FRAME], obs[:, GOAL]], dim=-1)
        return self._pack(obs, worker, task, phase).reshape(*lead, -1)



def load_mts3_planning(mts3_path: str | Path, latent_path: str | Path, n_envs: int = 1, device: str = "auto",
                       mode: str | None = None) -> tuple[Mts3Planning, dict]:
    """An MTS3 checkpoint's dynamics with a TD-MPC2 checkpoint's reward, value and policy.

    Returns the adapter and both checkpoints' metadata.
    """
    learner, latent, info = load_pair(mts3_path, latent_path, device, mode)
    return Mts3Planning(learner, latent, n_envs), info


def load_pair(mts3_path: str | Path, latent_path: str | Path, device: str = "auto",
              mode: str | None = None) -> tuple[Mts3Learner, WorldModelPlanning, dict]:
    """(MTS3 learner, TD-MPC2 planning model, metadata); refuses mismatched tasks in one line."""
    from tawm_data.common.errors import UserError
    from tawm_models.checkpoint import load_checkpoint
    from tawm_models.device import resolve_device
    from tawm_models.planner_models import load_planning_model

    dev = resolve_device(device)
    ckpt = load_checkpoint(mts3_path, map_location=dev)
    if ckpt.get("kind") != "mts3":
        raise UserError(f"{mts3_path} is a {ckpt.get('kind')!r} checkpoint, not MTS3: pass an MTS3 run first")
    latent, latent_info = load_planning_model(latent_path, str(dev), mode)
    if ckpt["dataset"]["task"] != latent_info["dataset"]["task"]:
        raise UserError(f"MTS3 was trained on {ckpt['dataset']['task']}, the latent model on "
                        f"{latent_info['dataset']['task']}: pair models of one task")
    learner = Mts3Learner.from_state_dict(ckpt["learner"], dev)
    info = {"mts3": {k: v for k, v in ckpt.items() if k not in ("learner", "trainer")}, "latent": latent_info}
    return learner, latent, info
