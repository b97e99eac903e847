"""Meta-World's reward and success at a stored state (docs/design.md §3).

We set the state, run ``mj_forward`` as Meta-World's ``step`` does, and call ``evaluate_state`` on
``env.data`` itself: several rewards read ``init_left_pad``/``init_right_pad``, live views into it.
"""

from __future__ import annotations

import warnings
from typing import Any

import mujoco
import numpy as np

from tawm_data.recording.physics import STATE_SPEC


class StateEvaluator:
    """Calls ``env.evaluate_state`` at stored states of ``env``'s current layout.

    Each call overwrites the simulator state in ``env.data``.
    """

    def __init__(self, env: Any) -> None:
        self.env = env

    def __call__(self, state: np.ndarray, obs: np.ndarray, action: np.ndarray) -> tuple[float, bool]:
        env = self.env
        mujoco.mj_setState(env.model, env.data, np.asarray(state, dtype=np.float64), STATE_SPEC)
        mujoco.mj_forward(env.model, env.data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reward, info = env.evaluate_state(np.asarray(obs, dtype=np.float64), np.asarray(action, dtype=np.float32))
        return float(reward), bool(info["success"])


def observation(frames: np.ndarray, i: int, k_prev: int, goal: np.ndarray) -> np.ndarray:
    """Meta-World's 39-D observation at row ``i``: frame, the frame ``k_prev`` rows earlier, goal.

    Before ``k_prev`` rows have elapsed the previous frame is the episode's first (as at reset).
    """
    return np.concatenate([frames[i], frames[max(i - k_prev, 0)], goal]).astype(np.float64)
