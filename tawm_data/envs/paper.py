"""Meta-World under the TAWM authors' protocol (arXiv:2506.08441's code): ``tawm-paper/<task>``.

An agent step at ``paper_dt`` runs one wrapper step (2 native ``env.step`` calls) at MuJoCo timestep
Δt mod 2.5 ms, when positive, then ⌊Δt / 2.5 ms⌋ wrapper steps at 2.5 ms (docs/design.md §7); its
reward is the last wrapper step's. Reset is the wrapper's (one hidden zero ``env.step``); ``warmup``
zero-action wrapper steps give a history model the authors' MTS3 warm-up. The observation's previous
frame is Meta-World's (one native step, 12.5 ms, earlier) or, with ``previous_frame="agent-step"``,
the frame one agent step earlier, as in the stores and ``tawm/<task>`` (docs/design.md §3).
"""

from __future__ import annotations

import warnings
from typing import Any, Literal

import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.common.observation import FRAME, PREVIOUS_FRAME
from tawm_data.common.rendering import DEFAULT_CAMERA, DEFAULT_SIZE
from tawm_data.common.units import format_ms
from tawm_data.envs.base import MetaWorldTaskEnv, seconds
from tawm_data.recording.tasks import NATIVE_PHYSICS_DT, start_episode

PAPER_PHYSICS_US = 2500
"""Meta-World's native timestep in µs: the authors' pieces are multiples of it plus a remainder."""


def paper_pieces(paper_dt: float) -> tuple[float, int]:
    """(Δt₀, n): the authors' split of an agent step at the paper's Δt into a remainder
    timestep Δt₀ (0 when none) and n wrapper steps at 2.5 ms. Exact in whole µs (the authors'
    ``dt // 0.0025`` in floats sometimes yields one piece fewer plus a 2.5 ms remainder: the
    same physics)."""
    us = round(paper_dt * 1e6)
    n, rest = divmod(us, PAPER_PHYSICS_US)
    return rest / 1e6, n


class PaperEnv(MetaWorldTaskEnv):
    """``gymnasium.make("tawm-paper/lever-pull-v3", paper_dt=0.0025)`` (seconds)."""

    protocol = "tawm-paper"

    def __init__(self, task: str, paper_dt: float | str = NATIVE_PHYSICS_DT, n_steps: int = 100,
                 metaworld_env: Any | None = None, warmup: int = 0, render_mode: str | None = None,
                 camera: str = DEFAULT_CAMERA, size: tuple[int, int] = DEFAULT_SIZE,
                 previous_frame: Literal["metaworld", "agent-step"] = "metaworld") -> None:
        paper_dt = seconds(paper_dt, "paper_dt")
        if round(paper_dt * 1e6) < 1:
            raise UserError(f"paper_dt = {format_ms(paper_dt)} must be at least 1 µs, e.g. paper_dt=0.0025")
        if n_steps < 1:
            raise UserError(f"n_steps = {n_steps} must be >= 1 (the authors use 100)")
        if warmup < 0:
            raise UserError(f"warmup = {warmup} must be >= 0 (zero-action steps before the episode)")
        if previous_frame not in ("metaworld", "agent-step"):
            raise UserError(f"previous_frame = {previous_frame!r}: use 'metaworld' or 'agent-step'")
        self.paper_dt, self.n_steps, self.warmup = float(paper_dt), int(n_steps), int(warmup)
        self.previous_frame = previous_frame
        self.remainder, self.pieces = paper_pieces(paper_dt)
        self.control_dt = 10.0 * self.paper_dt  # docs/design.md §1: an agent step is 10·Δt of physics
        self.physics_dt = NATIVE_PHYSICS_DT
        super().__init__(task, metaworld_env, render_mode, camera, size)
        self.native_calls = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        env = self.mw
        self._draw_layout(seed)  # reset to it at 2.5 ms
        start_episode(env, NATIVE_PHYSICS_DT)
        wrapper_steps = self.pieces + (self.remainder > 0)
        # The authors scale the episode's step budget with the pieces per agent step.
        env.max_path_length = 1 + 2 * (wrapper_steps * self.n_steps + self.warmup)
        obs = np.concatenate([env._prev_obs, env._prev_obs, env._get_pos_goal()]).astype(np.float64)
        self._native(np.zeros(4))  # the wrapper's reset step; the agent keeps the reset observation
        # The authors' MTS3 protocol: zero-action steps at the default Δt (2.5 ms, one wrapper
        # step each) fill the model's history before the episode's agent steps.
        self.warmup_obs, self.warmup_act = [self._observation(obs)], []
        for _ in range(self.warmup):
            obs = np.asarray(self._wrapper_step(np.zeros(4))[0], dtype=np.float64)
            self.warmup_obs.append(self._observation(obs))
            self.warmup_act.append(np.zeros(4))
        self.native_calls, self._steps = 0, 0
        self._t0 = float(env.data.time)
        self._last = np.asarray(obs, dtype=np.float64)
        return self._observation(obs), self._info(False)

    def _native(self, action: np.ndarray) -> tuple[np.ndarray, float, dict]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Meta-World warns on every call at a foreign timestep
            obs, reward, _, _, info = self.mw.step(np.array(action, dtype=np.float32))
        self.native_calls += 1
        return obs, float(reward), info

    def _wrapper_step(self, action: np.ndarray) -> tuple[np.ndarray, float, dict]:
        total = 0.0
        for _ in range(2):
            obs, reward, info = self._native(action)
            total += reward
        return obs, total, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        env = self.mw
        a = np.clip(self._check_action(action), -1.0, 1.0)
        if self.remainder > 0:
            env.model.opt.timestep = self.remainder
            obs, reward, info = self._wrapper_step(a)
        env.model.opt.timestep = NATIVE_PHYSICS_DT
        for _ in range(self.pieces):
            obs, reward, info = self._wrapper_step(a)
        self._steps += 1
        obs = np.array(obs, dtype=np.float64)
        if self.previous_frame == "agent-step":
            obs[PREVIOUS_FRAME] = self._last[FRAME]
        self._last = obs
        return (self._observation(obs), reward, False, self._steps >= self.n_steps,
                self._info(bool(info["success"])))
