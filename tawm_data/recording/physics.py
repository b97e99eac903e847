"""The action semantics of docs/design.md §2, physics step by physics step: before each step of
h the mocap target moves ``a[0:3] / 100 * h / 0.0125`` m, clipped to the mocap box, and
``ctrl = (a[3], -a[3])`` is held.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from tawm_data.recording.tasks import NATIVE_CONTROL_DT

MOCAP_QUAT = np.array([1.0, 0.0, 1.0, 0.0])
STATE_SPEC = int(
    mujoco.mjtState.mjSTATE_PHYSICS
    | mujoco.mjtState.mjSTATE_MOCAP_POS
    | mujoco.mjtState.mjSTATE_MOCAP_QUAT
    | mujoco.mjtState.mjSTATE_WARMSTART
    | mujoco.mjtState.mjSTATE_CTRL
    | mujoco.mjtState.mjSTATE_TIME
)
"""The state spec every store uses: with WARMSTART, replay from any row is bit-exact."""


def clip_action(action: np.ndarray) -> np.ndarray:
    """The applied action: clipped to [-1, 1], as float32 (the stored dtype)."""
    return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)


def mocap_delta(action: np.ndarray, physics_dt: float) -> np.ndarray:
    """The mocap displacement (m) of one physics step under ``action``."""
    return np.asarray(action[:3], dtype=np.float64) / 100.0 * (physics_dt / NATIVE_CONTROL_DT)


def mocap_path(start: np.ndarray, delta: np.ndarray, n: int, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Mocap positions before each of ``n`` steps: ``p_t = clip(p_{t-1} + delta)``, bit for bit
    (inside the box each axis is monotone, so clipping the running sum is the same)."""
    inside = bool(((start >= low) & (start <= high)).all())
    if inside and n == 1:  # the common short hold: skip the accumulate machinery
        return np.minimum(np.maximum(start + delta, low), high)[None]
    if inside:
        steps = np.empty((n, 3))
        steps[0] = start + delta
        steps[1:] = delta
        return np.minimum(np.maximum(np.add.accumulate(steps, axis=0), low), high)
    out = np.empty((n, 3))
    pos = np.array(start, dtype=np.float64)
    for t in range(n):
        pos = np.minimum(np.maximum(pos + delta, low), high)
        out[t] = pos
    return out


def apply_inputs(env: Any, action: np.ndarray) -> None:
    """Set the held inputs of ``action`` (gripper ctrl, mocap orientation) on ``env.data``."""
    env.data.ctrl[:] = (action[3], -action[3])
    env.data.mocap_quat[0] = MOCAP_QUAT


def physics_step(env: Any, action: np.ndarray, physics_dt: float) -> None:
    """One physics step under ``action`` from the state now in ``env.data`` (the reference path)."""
    data = env.data
    apply_inputs(env, action)
    data.mocap_pos[0] = np.clip(data.mocap_pos[0] + mocap_delta(action, physics_dt), env.mocap_low, env.mocap_high)
    mujoco.mj_step(env.model, data)


def get_state(env: Any, out: np.ndarray | None = None) -> np.ndarray:
    if out is None:
        out = np.empty(mujoco.mj_stateSize(env.model, STATE_SPEC))
    mujoco.mj_getState(env.model, env.data, out, STATE_SPEC)
    return out


def set_state(env: Any, state: np.ndarray) -> None:
    mujoco.mj_setState(env.model, env.data, np.asarray(state, dtype=np.float64), STATE_SPEC)


def hold(env: Any, action: np.ndarray, n: int, physics_dt: float, states: np.ndarray | None = None,
         after_step: Callable[[int], None] | None = None) -> None:
    """Hold ``action`` for ``n`` physics steps from ``env.data``: docs/design.md §2's one stepping,
    shared by the recorder and ``tawm/<task>``. ``states[t]`` receives the state step t starts from
    (a store row's); ``after_step(t)`` runs after step t, while position-dependent quantities
    still describe its start state."""
    model, data = env.model, env.data
    path = mocap_path(np.array(data.mocap_pos[0]), mocap_delta(action, physics_dt), n, env.mocap_low, env.mocap_high)
    if states is not None:
        mujoco.mj_getState(model, data, states[0], STATE_SPEC)
    apply_inputs(env, action)
    for t in range(n):
        if t and states is not None:
            mujoco.mj_getState(model, data, states[t], STATE_SPEC)
        data.mocap_pos[0] = path[t]
        mujoco.mj_step(model, data)
        if after_step is not None:
            after_step(t)
