"""What both protocols' Gymnasium environments share: the Meta-World env, spaces, seeded layouts.

``reset(seed=s)`` draws the layout from ``np.random.default_rng(s)``'s stream, as the recorder
does, so it rebuilds the store's episode with ``meta/seed`` s. Observations are float32 (docs/design.md
§3), ``dt`` is the control period, ``spec.max_episode_steps`` the episode's agent steps.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.common.rendering import (
    DEFAULT_CAMERA,
    DEFAULT_SIZE,
    RENDER_MODES,
    SceneRenderer,
    check_render_mode,
)
from tawm_data.common.units import format_ms, parse_time
from tawm_data.recording.physics import get_state
from tawm_data.recording.tasks import (
    MAX_PHYSICS_DT,
    MIN_PHYSICS_DT,
    check_task,
    draw_layout,
    make_env,
)


def seconds(value: float | str, name: str) -> float:
    """A time argument in seconds; a string must carry its unit (``"25ms"``, ``"0.025s"``)."""
    if isinstance(value, str):
        try:
            return parse_time(value)
        except UserError as err:
            raise UserError(f"{name}: {err}") from None
    return float(value)


def check_physics_dt(physics_dt: float | str) -> float:
    """``physics_dt`` if it is in docs/design.md §1's range [0.5 ms, 2.5 ms], else a UserError."""
    physics_dt = seconds(physics_dt, "physics_dt")
    if not MIN_PHYSICS_DT - 1e-12 <= physics_dt <= MAX_PHYSICS_DT + 1e-12:
        raise UserError(f"physics_dt = {format_ms(physics_dt)} is out of range: use a value in [0.5ms, 2.5ms] "
                        "(seconds in code, e.g. physics_dt=0.0005)")
    return float(physics_dt)


def frame(env: Any) -> np.ndarray:
    """Meta-World's 18-D frame of the kinematics now in ``env.data``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.array(env._get_curr_obs_combined_no_goal(), dtype=np.float64)


class MetaWorldTaskEnv(gym.Env):
    """A Meta-World v3 task with Meta-World's spaces and seeded layouts; subclasses step it."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 40}
    protocol = ""
    """``"ours"`` (docs/design.md §2-§3) or ``"tawm-paper"`` (the authors' stepping)."""
    control_dt = 0.0
    """Seconds of simulated time per agent step (the Δt a model is given)."""
    physics_dt = 0.0
    """MuJoCo's timestep (s) of the protocol's physics steps."""
    n_steps = 0
    """Agent steps per episode (then ``truncated``)."""
    _t0 = 0.0
    _spec = None

    def __init__(self, task: str, metaworld_env: Any | None = None, render_mode: str | None = None,
                 camera: str = DEFAULT_CAMERA, size: tuple[int, int] = DEFAULT_SIZE) -> None:
        self.task = check_task(task)
        self.render_mode = check_render_mode(render_mode)
        # A caller that runs many envs one after another (the closed loop) may lend its own
        # Meta-World env of the task: every reset rebuilds the episode from its seed alone.
        self.mw = metaworld_env if metaworld_env is not None else make_env(task)
        # make_env dropped Meta-World's cached goal-hiding space; env.observation_space is still
        # the one cached at construction (goal bounds zero), so take the recomputed one.
        space = self.mw.sawyer_observation_space
        self.observation_space = gym.spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32),
                                                dtype=np.float32)
        self.action_space = self.mw.action_space
        self.layout = np.empty(0)
        # RecordVideo plays frames at this rate: one frame per agent step is real time.
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.control_dt))}
        self._scene = SceneRenderer(self.mw.model, camera, tuple(size)) if self.render_mode else None

    @property
    def dt(self) -> float:
        """Seconds of simulated time per agent step: Gymnasium's MuJoCo envs' name for ``control_dt``."""
        return self.control_dt

    @property
    def spec(self) -> Any:
        """The env spec; ``max_episode_steps`` is the episode's agent steps where ``gymnasium.make`` left it None."""
        return self._spec

    @spec.setter
    def spec(self, value: Any) -> None:
        # gymnasium.make writes max_episode_steps=None here; d3rlpy and Minari read the length from it.
        if value is not None and value.max_episode_steps is None:
            value = dataclasses.replace(value, max_episode_steps=self.n_steps)
        self._spec = value

    def render(self) -> np.ndarray | None:
        """An RGB frame (height, width, 3, uint8) of the scene now, with ``render_mode="rgb_array"``."""
        return None if self._scene is None else self._scene.render(self.mw.data)

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()

    def _check_action(self, action: Any) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise UserError(f"action has shape {a.shape}: give 4 numbers (hand velocity xyz, gripper) in [-1, 1]")
        if not np.isfinite(a).all():
            raise UserError(f"action {a.tolist()} is not finite: give 4 finite numbers in [-1, 1] "
                            "(values outside are clipped)")
        return a

    def _observation(self, obs: np.ndarray) -> np.ndarray:
        # The stores keep frames as float32: the env's observations are the exports' values exactly.
        return obs.astype(np.float32)

    def _draw_layout(self, seed: int | None) -> None:
        gym.Env.reset(self, seed=seed)  # np_random: np.random.default_rng(seed)'s stream
        self.layout = draw_layout(self.mw, self.np_random)

    def _info(self, success: bool) -> dict[str, Any]:
        return {"success": bool(success), "control_dt": self.control_dt, "physics_dt": self.physics_dt,
                "protocol": self.protocol, "time": self.time}

    @property
    def sim_state(self) -> np.ndarray:
        """The simulator state now, as a store row holds it (``data/sim_state``)."""
        return get_state(self.mw)

    @property
    def time(self) -> float:
        """Simulated seconds since the agent's first step."""
        return float(self.mw.data.time) - self._t0
