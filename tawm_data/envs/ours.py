"""Meta-World under docs/design.md's protocol as a Gymnasium env: ``tawm/<task>``.

One agent step holds the clipped action for k physics steps of h (``dt`` = k·``physics_dt``) with the
recorder's stepping (§2); the observation is Meta-World's 39-D one at the state reached (§3),
reward and success ``evaluate_state`` there. After ``duration`` seconds the episode is truncated.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.common.rendering import DEFAULT_CAMERA, DEFAULT_SIZE
from tawm_data.common.units import format_ms, steps_of
from tawm_data.envs.base import MetaWorldTaskEnv, check_physics_dt, frame, seconds
from tawm_data.recording import physics
from tawm_data.recording.evaluation import StateEvaluator
from tawm_data.recording.tasks import start_episode

DEFAULT_DT, DEFAULT_PHYSICS_DT, DEFAULT_DURATION = 0.025, 0.0005, 6.25
"""Defaults (s): the fixed-Δt baseline's 25 ms (docs/design.md §1), and collect's h and episode length,
so ``gymnasium.make`` at a Δt gives the env that a default store's Minari export at that Δt recovers."""


def episode_steps(duration: float, dt: float) -> int:
    """Agent steps of an episode of ``duration`` seconds at control period ``dt`` (at least one)."""
    return max(1, int(duration / dt + 1e-9))


class TawmEnv(MetaWorldTaskEnv):
    """``gymnasium.make("tawm/lever-pull-v3", dt=0.025, physics_dt=0.0005)`` (times in seconds);
    ``render_mode="rgb_array"`` renders ``camera`` at ``size`` = (height, width) pixels."""

    protocol = "ours"

    def __init__(self, task: str, dt: float | str = DEFAULT_DT, physics_dt: float | str = DEFAULT_PHYSICS_DT,
                 duration: float | str = DEFAULT_DURATION, metaworld_env: Any | None = None,
                 render_mode: str | None = None, camera: str = DEFAULT_CAMERA,
                 size: tuple[int, int] = DEFAULT_SIZE) -> None:
        self.physics_dt = check_physics_dt(physics_dt)
        self.k = steps_of(seconds(dt, "dt"), self.physics_dt, "dt")
        self.control_dt = self.k * self.physics_dt
        self.duration = seconds(duration, "duration")
        if self.control_dt > self.duration + 1e-12:
            raise UserError(f"dt = {format_ms(self.control_dt)} is longer than duration = {format_ms(self.duration)}: "
                            "times are in seconds in code (dt=0.025 is 25 ms)")
        self.n_steps = episode_steps(self.duration, self.control_dt)
        super().__init__(task, metaworld_env, render_mode, camera, size)
        self.evaluate = StateEvaluator(self.mw)
        self._state = np.empty(mujoco.mj_stateSize(self.mw.model, physics.STATE_SPEC))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        env = self.mw
        self._draw_layout(seed)
        start_episode(env, self.physics_dt)
        mujoco.mj_kinematics(env.model, env.data)  # the frame of the state reached (docs/design.md §3)
        self.goal = np.array(env._get_pos_goal(), dtype=np.float64)
        self._prev = frame(env)
        self._steps = 0
        return self._observation(np.concatenate([self._prev, self._prev, self.goal])), self._info(False)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        env = self.mw
        a = physics.clip_action(self._check_action(action))
        physics.hold(env, a, self.k, self.physics_dt)
        mujoco.mj_kinematics(env.model, env.data)
        now = frame(env)
        obs = np.concatenate([now, self._prev, self.goal])
        self._prev = now
        # evaluate_state runs mj_forward on env.data; restoring the full state (warm start
        # included) keeps the trajectory bit-identical to one that was never evaluated.
        state = physics.get_state(env, self._state)
        reward, success = self.evaluate(state, obs, a)
        physics.set_state(env, state)
        self._steps += 1
        return self._observation(obs), reward, False, self._steps >= self.n_steps, self._info(success)
