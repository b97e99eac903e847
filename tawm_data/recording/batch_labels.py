"""Meta-World's reward and success for a whole episode at once (docs/design.md §3).

For the paper's nine tasks this computes the v2 reward formulas over arrays of the positions the
recorder copies while stepping, equal to ``evaluate_state`` at every row in float64
(``tests/tawm_data/test_batch_labels.py``); other tasks keep the per-row path. To agree bit for bit:
squares go through C ``pow`` per element (:func:`_pow2`), norms through the same ``dot`` per row
(:func:`_norm`), and the caging term is float32 where Meta-World's is (:func:`_caging_base`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from tawm_data.recording.physics import STATE_SPEC

# Meta-World's tolerance() sigmoids at value 0.1 at the margin, with its scale expressions.
_LONG_TAIL_SCALE, _GAUSSIAN_SCALE = np.sqrt(1 / 0.1 - 1), np.sqrt(-2 * np.log(0.1))


def _pow2(x: np.ndarray) -> np.ndarray:
    # Each element squared as a NumPy scalar, Meta-World's own ``** 2`` (scalar math calls C pow):
    # NumPy's array pow loop is SIMD on AVX-512 CPUs and there rounds as x * x, not as pow.
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(over="ignore"):  # inf, as the scalar gives (math.pow would raise)
        return np.fromiter((v**2 for v in x.ravel()), np.float64, x.size).reshape(x.shape)


def _norm(v: np.ndarray) -> np.ndarray:
    """Row norms of (N, k), each as ``np.linalg.norm`` computes one vector's."""
    v = np.ascontiguousarray(v, dtype=np.float64)
    return np.sqrt(np.fromiter((r.dot(r) for r in v), np.float64, len(v)))


def tolerance(x: np.ndarray, lower: float, upper: float, margin: np.ndarray | float,
              sigmoid: str = "long_tail") -> np.ndarray:
    """Meta-World's ``reward_utils.tolerance`` (long_tail or gaussian, value 0.1 at the margin),
    per element. ``margin`` may vary per row; where it is 0 the value is 1 in bounds and 0 outside.
    """
    x = np.asarray(x, dtype=np.float64)
    margin = np.broadcast_to(np.asarray(margin, dtype=np.float64), x.shape)
    in_bounds = np.logical_and(lower <= x, x <= upper)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # as Meta-World's scalars: 1/inf = 0
        d = np.where(x < lower, lower - x, x - upper) / margin
        if sigmoid == "long_tail":
            sig = 1 / (_pow2(d * _LONG_TAIL_SCALE) + 1)
        elif sigmoid == "gaussian":
            sig = np.exp(-0.5 * _pow2(d * _GAUSSIAN_SCALE))
        else:
            raise ValueError(f"no twin of Meta-World's {sigmoid!r} sigmoid")
    return np.where(in_bounds, 1.0, np.where(margin == 0, 0.0, sig))


def hamacher(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Meta-World's ``hamacher_product`` per element: ab / (a + b - ab), 0 where that is 0/0."""
    denominator = a + b - (a * b)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denominator > 0, (a * b) / denominator, 0.0)


_SITES, _BODIES = ("rightEndEffector", "leftEndEffector"), ("leftpad", "rightpad")
_EXTRA_SITES = {"assembly-v3": ("RoundNut",)}
"""Sites a task's reward reads beyond the two fingers."""


def label_rows(task: str, env: Any) -> dict[str, list[int]]:
    """The simulator rows a task's twin reads, for the recorder's gatherer (none without a twin)."""
    return _rows(task, env) if task in BATCH_LABELS else {}


def _sites(task: str) -> tuple[str, ...]:
    return _SITES + _EXTRA_SITES.get(task, ())


def _rows(task: str, env: Any) -> dict[str, list[int]]:
    m = env.model
    return {"site_xpos": [m.site(n).id for n in _sites(task)], "xpos": [m.body(n).id for n in _BODIES]}


class Rows:
    """What the rewards read at rows 1..N-1: sites (the two fingers first), the two pads, qpos, frame, action."""

    def __init__(self, env: Any, task: str, sites: np.ndarray, pads: np.ndarray, states: np.ndarray,
                 frames: np.ndarray, actions: np.ndarray) -> None:
        self.site = dict(zip(_sites(task), np.moveaxis(sites, 1, 0), strict=True))
        self.tcp = (self.site["rightEndEffector"] + self.site["leftEndEffector"]) / 2.0  # SawyerXYZEnv.tcp_center
        self.left_pad, self.right_pad = pads[:, 0], pads[:, 1]
        q0 = mujoco.mj_stateSize(env.model, mujoco.mjtState.mjSTATE_TIME)  # the state vector: time, qpos, ...
        self.qpos = np.asarray(states, dtype=np.float64)[1:, q0 : q0 + env.model.nq]
        frames = np.asarray(frames, dtype=np.float64)[1:]
        self.frame, self.gripper_open, self.hand, self.obj = frames, frames[:, 3], frames[:, :3], frames[:, 4:7]
        self.action = np.asarray(actions, dtype=np.float32)[:-1]  # row j is reached under a_{j-1}

    def joint(self, env: Any, name: str) -> np.ndarray:
        """A 1-dof joint's qpos at each row."""
        return self.qpos[:, env.model.jnt_qposadr[env.model.joint(name).id]]

    @classmethod
    def from_states(cls, env: Any, task: str, states: np.ndarray, frames: np.ndarray, actions: np.ndarray) -> Rows:
        """Set each row's state and run ``mj_kinematics`` (the positions these rewards read are
        kinematic; ``mj_forward`` recomputes them bit-identically first)."""
        m, d = env.model, env.data
        rows = _rows(task, env)
        n = len(states) - 1
        # Whole-array copies per row, indexed afterwards: cheaper than gathers per row.
        site_xpos, xpos = np.empty((n, m.nsite, 3)), np.empty((n, m.nbody, 3))
        for j in range(n):
            mujoco.mj_setState(m, d, states[j + 1], STATE_SPEC)
            mujoco.mj_kinematics(m, d)
            site_xpos[j], xpos[j] = d.site_xpos, d.xpos
        return cls(env, task, site_xpos[:, rows["site_xpos"]], xpos[:, rows["xpos"]], states, frames, actions)

    @classmethod
    def from_gathered(cls, env: Any, task: str, gatherer: Any, states: np.ndarray, frames: np.ndarray,
                      actions: np.ndarray) -> Rows:
        """The rows the recorder's gatherer copied while stepping (no second pass)."""
        rows, n = _rows(task, env), len(states)
        sites, pads = gatherer.gathered("site_xpos", rows["site_xpos"], n), gatherer.gathered("xpos", rows["xpos"], n)
        return cls(env, task, sites[1:], pads[1:], states, frames, actions)


def _lever_pull(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerLeverPullEnvV3.compute_reward (v2) and its success, lever_error <= π/24."""
    scale, offset = np.array([4.0, 1.0, 4.0]), np.array([0.0, 0.055, 0.07])
    shoulder_to_lever = (r.hand + offset - r.obj) * scale
    shoulder_to_lever_init = (env.init_tcp + offset - env._lever_pos_init) * scale
    ready_to_lift = tolerance(_norm(shoulder_to_lever), 0, 0.02, np.linalg.norm(shoulder_to_lever_init))
    lever_error = np.abs(-r.joint(env, "LeverAxis") - np.pi / 2.0)
    target = env._target_pos
    in_place = tolerance(_norm(r.obj - target), 0, 0.04, float(np.linalg.norm(env._lever_pos_init - target)))
    return 10.0 * hamacher(ready_to_lift, in_place), lever_error <= np.pi / 24


def _caging_base(env: Any, r: Rows, obj_radius: float, pad_success_thresh: float, xz_thresh: float,
                 obj: np.ndarray | None = None, effort: float = 1.0,
                 reach_radius: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SawyerXYZEnv._gripper_caging_reward: high density, or medium density with ``reach_radius``
    (its object_reach_radius); ``effort``: its desired gripper effort.

    Returns the value in float64 and in float32 and where Meta-World computes it in float32:
    its ``gripper_closed`` is a float32 scalar when 0 < a[3] <= effort (a Python 0 or 1.0
    otherwise), and under NumPy 2's promotion the Python floats it meets are then rounded to float32.
    """
    obj = r.obj if obj is None else obj
    pad_y = np.stack([r.left_pad[:, 1], r.right_pad[:, 1]], axis=1)
    pad_to_obj = np.abs(pad_y - obj[:, 1:2])
    margin = np.abs(np.abs(pad_y - env.obj_init_pos[1]) - pad_success_thresh)
    caging_lr = [tolerance(pad_to_obj[:, i], obj_radius, pad_success_thresh, margin[:, i]) for i in range(2)]
    caging_y = hamacher(*caging_lr)
    xz = [0, 2]
    xz_margin = np.linalg.norm(env.obj_init_pos[xz] - env.init_tcp[xz]) - xz_thresh
    caging_xz = tolerance(_norm(r.tcp[:, xz] - obj[:, xz]), 0, xz_thresh, xz_margin)
    caging = hamacher(caging_y, caging_xz)
    grip = r.action[:, -1]
    gripping = np.where(caging > 0.97, np.clip(grip.astype(np.float64), 0, effort) / effort, 0.0)
    caging32 = caging.astype(np.float32)
    if reach_radius is None:
        value64 = (hamacher(caging, gripping) + caging) / 2
        value32 = (hamacher(caging32, grip / np.float32(effort)) + caging32) / 2
    else:
        reach_margin = abs(np.linalg.norm(env.obj_init_pos - env.init_tcp) - reach_radius)
        reach = tolerance(_norm(obj - r.tcp), 0, reach_radius, reach_margin)
        value64 = (hamacher(caging, gripping) + reach) / 2
        value32 = (hamacher(caging32, grip / np.float32(effort)) + reach.astype(np.float32)) / 2
    return value64, value32, (caging > 0.97) & (grip > 0) & (grip <= effort)


def _grasped_in_place(grasped64: np.ndarray, grasped32: np.ndarray, in_float32: np.ndarray, in_place: np.ndarray,
                      bonus: np.ndarray, bonus_rows: np.ndarray) -> np.ndarray:
    """``hamacher(grasped, in_place)``, plus ``bonus`` on ``bonus_rows``, in each row's dtype (see
    :func:`_caging_base`): the handle-pull, basketball and pick-out-of-hole pattern."""
    reward64 = hamacher(grasped64, in_place)
    reward32 = hamacher(grasped32, in_place.astype(np.float32))
    reward64 = np.where(bonus_rows, reward64 + bonus, reward64)
    reward32 = np.where(bonus_rows, reward32 + bonus.astype(np.float32), reward32)
    return np.where(in_float32, reward32.astype(np.float64), reward64)


def _grab_and_place(grab64: np.ndarray, grab32: np.ndarray, in_float32: np.ndarray, in_place: np.ndarray,
                    quat: np.ndarray) -> np.ndarray:
    """``(2 grab + 6 in_place) * quat`` in each row's dtype: the hammer and assembly pattern."""
    reward64 = (2.0 * grab64 + 6.0 * in_place) * quat
    reward32 = (2.0 * grab32 + (6.0 * in_place).astype(np.float32)) * quat.astype(np.float32)
    return np.where(in_float32, reward32.astype(np.float64), reward64)


def _snap_x(obj: np.ndarray, hand: np.ndarray, half_length: float) -> np.ndarray:
    """The handle's x snapped to the hand's within half its length (hammer, assembly)."""
    out = obj.copy()
    close = np.abs(obj[:, 0] - hand[:, 0]) < half_length
    out[close, 0] = hand[close, 0]
    return out


def _quat_reward(r: Rows, ideal: list[float], scale: float) -> np.ndarray:
    """``max(1 - |q - ideal| / scale, 0)`` of the object's quaternion (hammer, box-close, assembly)."""
    return np.maximum(1.0 - _norm(r.frame[:, 7:11] - np.array(ideal)) / scale, 0.0)


def _handle_pull(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerHandlePullEnvV3.compute_reward (v2) and its success, target_to_obj <= TARGET_RADIUS."""
    radius, target = env.TARGET_RADIUS, env._target_pos
    target_to_obj = np.abs(target[2] - r.obj[:, 2])
    in_place = tolerance(target_to_obj, 0, radius, abs(target[2] - env.obj_init_pos[2]))
    grasped64, grasped32, in_float32 = _caging_base(env, r, obj_radius=0.022, pad_success_thresh=0.05, xz_thresh=0.01)
    near = (_norm(r.obj - r.tcp) < 0.035) & (r.gripper_open > 0) & (r.obj[:, 1] - 0.01 > env.obj_init_pos[2])
    reward = _grasped_in_place(grasped64, grasped32, in_float32, in_place, 1.0 + 5.0 * in_place, near)
    return np.where(target_to_obj < radius, 10.0, reward), target_to_obj <= radius


def _basketball(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerBasketballEnvV3.compute_reward (v2) and its success, obj_to_target <= TARGET_RADIUS."""
    radius, scale = env.TARGET_RADIUS, np.array([1.0, 1.0, 2.0])
    target = np.array(env._target_pos, dtype=np.float64)
    target[2] = 0.3
    target_to_obj = _norm((r.obj - target) * scale)
    in_place = tolerance(target_to_obj, 0, radius, np.linalg.norm((env.obj_init_pos - target) * scale))
    grasped64, grasped32, in_float32 = _caging_base(env, r, obj_radius=0.025, pad_success_thresh=0.06, xz_thresh=0.005)
    near = (_norm(r.obj - r.tcp) < 0.035) & (r.gripper_open > 0) & (r.obj[:, 2] - 0.01 > env.obj_init_pos[2])
    grasped64, in_float32 = np.where(near, 1.0, grasped64), in_float32 & ~near  # a Python 1.0 there
    reward = _grasped_in_place(grasped64, grasped32, in_float32, in_place, 1.0 + 5.0 * in_place, near)
    return np.where(target_to_obj < radius, 10.0, reward), target_to_obj <= radius


def _hammer(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerHammerEnvV3.compute_reward (v2) and its success, the nail's joint past 0.09."""
    head = r.obj + np.array([0.16, 0.06, 0.0])
    threshed = _snap_x(r.obj, r.hand, type(env).HAMMER_HANDLE_LENGTH / 2.0)
    grab = _caging_base(env, r, obj_radius=0.015, pad_success_thresh=0.02, xz_thresh=0.01, obj=threshed)
    in_place = 0.1 * (head[:, 2] > 0.02).astype(np.float64) + 0.9 * tolerance(_norm(env._target_pos - head), 0, 0.02, 0.2)
    reward = _grab_and_place(*grab, in_place, _quat_reward(r, [1.0, 0.0, 0.0, 0.0], 0.4))
    success = r.joint(env, "NailSlideJoint") > 0.09
    return np.where(success & (reward > 5.0), 10.0, reward), success


def _pick_out_of_hole(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerPickOutOfHoleEnvV3.compute_reward (v2) and its success, obj_to_target <= 0.07."""
    target, init = env._target_pos, env.obj_init_pos
    obj_to_target, tcp_to_obj = _norm(r.obj - target), _norm(r.obj - r.tcp)
    radius = _norm(r.tcp[:, :2] - init[:2])  # the floor is a funnel around the initial object
    with np.errstate(invalid="ignore", divide="ignore"):
        floor = np.where(radius <= 0.03, 0.0, 0.015 * np.log(radius - 0.03) + 0.15)
    above_floor = np.where(r.tcp[:, 2] >= floor, 1.0, tolerance(np.maximum(floor - r.tcp[:, 2], 0.0), 0.0, 0.01, 0.02))
    grasped64, grasped32, in_float32 = _caging_base(env, r, obj_radius=0.015, pad_success_thresh=0.02, xz_thresh=0.03,
                                                    effort=0.1)
    in_place = tolerance(obj_to_target, 0, 0.02, float(np.linalg.norm(init - target)))
    grasp = (tcp_to_obj < 0.04) & (r.obj[:, 2] - 0.02 > init[2]) & ~(r.gripper_open < 0.33)
    bonus = 1.0 + 5.0 * hamacher(in_place, above_floor)
    reward = _grasped_in_place(grasped64, grasped32, in_float32, in_place, bonus, grasp)
    return np.where(obj_to_target < env.TARGET_RADIUS, 10.0, reward), obj_to_target <= 0.07


def _box_close(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerBoxCloseEnvV3.compute_reward (v2) and its success, the lid within 0.08 of the box."""
    grab = ((np.clip(r.action[:, 3], -1, 1) + 1.0) / 2.0).clip(0.0, 1.0).astype(np.float64)  # float32, as there
    quat = _quat_reward(r, [0.707, 0, 0, 0.707], 0.2)
    hand, lid = r.hand, r.obj + np.array([0.0, 0.0, 0.02])
    radius = _norm(hand[:, :2] - lid[:, :2])  # the floor is a funnel around the lid's handle
    with np.errstate(invalid="ignore", divide="ignore"):
        floor = np.where(radius <= 0.02, 0.0, 0.04 * np.log(radius - 0.02) + 0.4)
    above_floor = np.where(hand[:, 2] >= floor, 1.0, tolerance(floor - hand[:, 2], 0.0, 0.01, floor / 2.0))
    ready_to_lift = hamacher(above_floor, tolerance(_norm(hand - lid), 0, 0.02, 0.5))
    lifted = 0.2 * (lid[:, 2] > 0.04).astype(np.float64) + 0.8 * tolerance(
        _norm((env._target_pos - lid) * np.array([1.0, 1.0, 3.0])), 0, 0.05, 0.25)
    reward = 2.0 * hamacher(grab, ready_to_lift) + 8.0 * lifted
    success = _norm(r.obj - env._target_pos) < 0.08
    return np.where(success, 10.0, reward) * quat, success


def _assembly(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerNutAssemblyEnvV3.compute_reward (v2) and its success, the nut aligned over the peg."""
    threshed = _snap_x(r.obj, r.hand, type(env).WRENCH_HANDLE_LENGTH / 2.0)
    grab = _caging_base(env, r, obj_radius=0.015, pad_success_thresh=0.02, xz_thresh=0.01, obj=threshed,
                        reach_radius=0.01)
    center = r.site["RoundNut"]
    pos_error = env._target_pos - center
    radius = _norm(pos_error[:, :2])
    success = (radius < 0.02) & (pos_error[:, 2] > 0.0)
    threshold = np.where(success, 0.02, 0.01)  # the funnel widens once the nut is on the peg
    with np.errstate(invalid="ignore", divide="ignore"):
        height = np.where(radius > threshold, 0.02 * np.log(radius - threshold) + 0.2, 0.0)
    pos_error[:, 2] = height - center[:, 2]
    lifted = (center[:, 2] > 0.02) | (radius < threshold)
    in_place = 0.1 * lifted.astype(np.float64) + 0.9 * tolerance(_norm(pos_error * np.array([1.0, 1.0, 3.0])), 0, 0.02, 0.4)
    reward = _grab_and_place(*grab, in_place, _quat_reward(r, [0.707, 0, 0, 0.707], 0.4))
    return np.where(success, 10.0, reward), success


def _sweep_caging(env: Any, r: Rows, obj_radius: float) -> np.ndarray:
    """SawyerSweepIntoGoalEnvV3._gripper_caging_reward. Its ``init_*_pad`` are live views of the
    pads' current positions (see tawm_data.recording.evaluation), so the margins use the current pads."""
    pad_margin, grip_margin, xz_margin = 0.05, obj_radius + 0.005, 0.01
    left = r.left_pad if _is_live(env, env.init_left_pad) else np.broadcast_to(env.init_left_pad, r.left_pad.shape)
    right = r.right_pad if _is_live(env, env.init_right_pad) else np.broadcast_to(env.init_right_pad, r.right_pad.shape)
    obj_y = r.obj[:, 1]
    d_left, d_right = r.left_pad[:, 1] - obj_y, obj_y - r.right_pad[:, 1]
    right_m, left_m = np.abs(np.abs(obj_y - right[:, 1]) - pad_margin), np.abs(np.abs(obj_y - left[:, 1]) - pad_margin)
    y_caging = hamacher(tolerance(d_right, obj_radius, pad_margin, right_m), tolerance(d_left, obj_radius, pad_margin, left_m))
    y_gripping = hamacher(tolerance(d_right, obj_radius, grip_margin, right_m),
                          tolerance(d_left, obj_radius, grip_margin, left_m))
    tcp_xz = r.tcp + np.stack([np.zeros(len(r.tcp)), -r.tcp[:, 1], np.zeros(len(r.tcp))], axis=1)
    obj_xz = r.obj + np.stack([np.zeros(len(r.obj)), -r.obj[:, 1], np.zeros(len(r.obj))], axis=1)
    init_obj_xz = env.obj_init_pos + np.array([0.0, -env.obj_init_pos[1], 0.0])
    init_tcp_xz = env.init_tcp + np.array([0.0, -env.init_tcp[1], 0.0])
    margin = np.linalg.norm(init_obj_xz - init_tcp_xz, ord=2) - xz_margin
    x_z_caging = tolerance(_norm(tcp_xz - obj_xz), 0, xz_margin, margin)
    caging = hamacher(y_caging, x_z_caging)
    return (caging + np.where(caging > 0.95, y_gripping, 0.0)) / 2


def _sweep_into(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerSweepIntoGoalEnvV3.compute_reward (v2) and its success, obj_to_target <= 0.05."""
    radius = 0.05
    target = np.column_stack([np.full(len(r.obj), env._target_pos[0]), np.full(len(r.obj), env._target_pos[1]),
                              r.obj[:, 2]])
    obj_to_target = _norm(r.obj - target)
    in_place = tolerance(obj_to_target, 0, radius, _norm(env.obj_init_pos - target))
    grasped = _sweep_caging(env, r, env.OBJ_RADIUS)
    reward = (2 * grasped) + (6 * hamacher(grasped, in_place))
    return np.where(obj_to_target < radius, 10.0, reward), obj_to_target <= radius


def _faucet_open(env: Any, r: Rows) -> tuple[np.ndarray, np.ndarray]:
    """SawyerFaucetOpenEnvV3.compute_reward (v2) and its success, target_to_obj <= 0.07."""
    radius, target = env._target_radius, env._target_pos
    obj = r.obj + np.array([-0.04, 0.0, 0.03])
    target_to_obj = _norm(obj - target)
    in_place = tolerance(target_to_obj, 0, radius, abs(np.linalg.norm(env.obj_init_pos - target) - radius))
    reach_margin = abs(np.linalg.norm(env.obj_init_pos - env.init_tcp) - 0.01)
    reach = tolerance(_norm(obj - r.tcp), 0, 0.01, reach_margin, sigmoid="gaussian")
    reward = (2 * reach + 3 * in_place) * 2
    return np.where(target_to_obj <= radius, 10.0, reward), target_to_obj <= 0.07


def _is_live(env: Any, array: np.ndarray) -> bool:
    return np.shares_memory(array, env.data.xpos)


BATCH_LABELS: dict[str, Callable[[Any, Rows], tuple[np.ndarray, np.ndarray]]] = {
    "lever-pull-v3": _lever_pull,
    "handle-pull-v3": _handle_pull,
    "sweep-into-v3": _sweep_into,
    "faucet-open-v3": _faucet_open,
    "basketball-v3": _basketball,
    "hammer-v3": _hammer,
    "pick-out-of-hole-v3": _pick_out_of_hole,
    "box-close-v3": _box_close,
    "assembly-v3": _assembly,
}
"""Tasks with a vectorised twin of their v2 reward: the TAWM paper's nine."""


def batch_label(task: str, env: Any, states: np.ndarray, frames: np.ndarray, actions: np.ndarray,
                gatherer: Any = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Reward and success for arriving at each row (NaN/False at row 0), or None for a task
    without a twin (or not on Meta-World's v2 reward), which then takes the per-row path.

    ``gatherer``: the recorder's :class:`~tawm_data.recording.frames.FrameGatherer`, built with
    :func:`label_rows` as its extra rows; without it each row's state is set again.
    """
    if task not in BATCH_LABELS or getattr(env, "reward_function_version", None) != "v2":
        return None
    reward = np.full(len(states), np.nan, dtype=np.float32)
    success = np.zeros(len(states), dtype=bool)
    if len(states) > 1:
        rows = (Rows.from_gathered(env, task, gatherer, states, frames, actions) if gatherer is not None
                else Rows.from_states(env, task, states, frames, actions))
        reward[1:], success[1:] = BATCH_LABELS[task](env, rows)
    return reward, success
