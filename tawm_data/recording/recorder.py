"""Record one episode at physics step h, driving MuJoCo directly (docs/design.md §2-§4).

Per physics step the loop (:func:`tawm_data.recording.physics.hold`, the stepping the ``tawm/<task>`` env
shares) does only C calls and copies: ``mj_getState`` into the row, set the precomputed mocap
target, ``mj_step``, and the frame gathers (after ``mj_step`` the kinematics in
``mjData`` are those of the state the step started from, i.e. the row just saved).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from tawm_data.common.observation import FRAME_DIM
from tawm_data.recording import physics
from tawm_data.recording.batch_labels import batch_label, label_rows
from tawm_data.recording.evaluation import StateEvaluator, observation
from tawm_data.recording.frames import FrameGatherer, FrameSpec
from tawm_data.recording.policies import MediumRecipe, design_kind, make_policy
from tawm_data.recording.schedule import PeriodDraw, episode_holds
from tawm_data.recording.tasks import NATIVE_CONTROL_DT, draw_layout, start_episode


@dataclass
class Episode:
    """One recorded episode: T physics steps, T + 1 rows."""

    sim_state: np.ndarray
    frame: np.ndarray
    action: np.ndarray
    time: np.ndarray
    hold: np.ndarray
    reward: np.ndarray
    success_row: np.ndarray
    rand_vec: np.ndarray
    goal: np.ndarray
    seed: int
    policy: str
    behaviour: str
    schedule: str
    success: bool
    discarded: str = ""
    index: int = -1
    first_success_row: int = -1

    @property
    def n_rows(self) -> int:
        return len(self.time)


class Recorder:
    """Records episodes of one task at one physics step; holds the env and frame spec."""

    def __init__(self, task: str, physics_dt: float, env: Any, spec: FrameSpec | None) -> None:
        self.task, self.h, self.env, self.spec = task, physics_dt, env, spec
        self.k_native = max(1, round(NATIVE_CONTROL_DT / physics_dt))
        self.state_size = mujoco.mj_stateSize(env.model, physics.STATE_SPEC)

    def _frames_fallback(self, states: np.ndarray) -> np.ndarray:
        env, out = self.env, np.empty((len(states), FRAME_DIM))
        scratch = mujoco.MjData(env.model)
        live, env.data = env.data, scratch
        try:
            for i, s in enumerate(states):
                mujoco.mj_setState(env.model, scratch, s, physics.STATE_SPEC)
                mujoco.mj_kinematics(env.model, scratch)
                out[i] = env._get_curr_obs_combined_no_goal()
        finally:
            env.data = live
        return out

    def record(
        self,
        seed: int,
        behaviour: str,
        duration: float,
        schedule: str,
        max_hold: float,
        recipe: MediumRecipe | None = None,
        label: bool = True,
        period: PeriodDraw | None = None,
    ) -> Episode:
        """Record one episode; ``label=False`` skips the reward/success pass (benchmarks only);
        ``period`` draws the ``period`` schedule's control period and lengths in decisions."""
        env, h = self.env, self.h
        model, data = env.model, env.data
        rng = np.random.default_rng(seed)
        layout = draw_layout(env, rng)
        start_episode(env, h)
        holds, schedule_label = episode_holds(schedule, duration, h, max_hold, rng, period)
        n_steps = int(holds.sum())
        policy = make_policy(behaviour, self.task, rng, recipe)
        goal = np.array(env._get_pos_goal(), dtype=np.float64)

        states = np.empty((n_steps + 1, self.state_size))
        actions = np.full((n_steps + 1, 4), np.nan, dtype=np.float32)
        hold_ids = np.full(n_steps + 1, -1, dtype=np.int64)
        gatherer = FrameGatherer(self.spec, n_steps + 1, label_rows(self.task, env) if label else None) if self.spec else None
        row = 0
        for hold_id, n in enumerate(holds):
            obs = self._boundary_obs(gatherer, states, row, goal) if policy.needs_obs else None
            action = physics.clip_action(policy.act(obs, n * h))
            actions[row : row + n] = action
            hold_ids[row : row + n] = hold_id
            gather = (lambda t, r=row: gatherer.gather(data, r + t)) if gatherer else None
            physics.hold(env, action, int(n), h, states[row : row + n], gather)
            row += int(n)
        mujoco.mj_getState(model, data, states[row], physics.STATE_SPEC)
        mujoco.mj_kinematics(model, data)
        if gatherer:
            gatherer.gather(data, row)
        frames = gatherer.frames(n_steps + 1) if gatherer else self._frames_fallback(states)
        if label:
            reward, success = self.label(states, frames, actions, goal, gatherer)
        else:
            reward, success = np.full(len(states), np.nan, np.float32), np.zeros(len(states), bool)
        hits = np.flatnonzero(success)
        return Episode(
            sim_state=states,
            frame=frames.astype(np.float32),
            action=actions,
            time=states[:, 0].copy(),
            hold=hold_ids,
            rand_vec=layout,
            goal=goal,
            seed=seed,
            policy=design_kind(behaviour),
            behaviour=behaviour,
            schedule=schedule_label,
            reward=reward,
            success_row=success,
            success=bool(len(hits)),
            discarded=self._problem(states),
            first_success_row=int(hits[0]) if len(hits) else -1,
        )

    def _boundary_obs(self, gatherer: FrameGatherer | None, states: np.ndarray, row: int, goal: np.ndarray) -> np.ndarray:
        """The policy's observation at a hold boundary (its previous frame 12.5 ms earlier)."""
        env = self.env
        mujoco.mj_kinematics(env.model, env.data)
        if gatherer is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                now = np.asarray(env._get_curr_obs_combined_no_goal())
            prev_row = max(row - self.k_native, 0)
            prev = self._frames_fallback(states[prev_row : prev_row + 1])[0] if prev_row < row else now
            return np.concatenate([now, prev, goal])
        gatherer.gather(env.data, row)
        prev_row = max(row - self.k_native, 0)
        both = gatherer.frames_at([row, prev_row])
        return np.concatenate([both[0], both[1], goal])

    def label(self, states: np.ndarray, frames: np.ndarray, actions: np.ndarray, goal: np.ndarray,
              gatherer: FrameGatherer | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Meta-World's reward and success for arriving at each row (NaN/False at row 0):
        ``evaluate_state(obs_j, a_{j-1})`` at row j, which reads no previous frame, so it labels a
        transition at any Δt ending there. The paper's nine tasks use
        :mod:`tawm_data.recording.batch_labels` on the rows ``gatherer`` copied."""
        if gatherer is not None and not gatherer.copies(label_rows(self.task, self.env)):
            gatherer = None
        fast = batch_label(self.task, self.env, states, frames, actions, gatherer)
        return fast if fast is not None else self.label_each_row(states, frames, actions, goal)

    def label_each_row(self, states: np.ndarray, frames: np.ndarray, actions: np.ndarray,
                       goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`label` by Meta-World's own ``evaluate_state``, one row at a time."""
        evaluate = StateEvaluator(self.env)
        reward = np.full(len(states), np.nan, dtype=np.float32)
        success = np.zeros(len(states), dtype=bool)
        for j in range(1, len(states)):
            reward[j], success[j] = evaluate(states[j], observation(frames, j, self.k_native, goal), actions[j - 1])
        return reward, success

    @staticmethod
    def truncate_at_success(ep: Episode) -> Episode:
        """The episode ended at its first success row (``--stop-on-success``)."""
        end = ep.first_success_row + 1
        action, hold = ep.action[:end].copy(), ep.hold[:end].copy()
        action[-1], hold[-1] = np.nan, -1
        return replace(ep, sim_state=ep.sim_state[:end], frame=ep.frame[:end], action=action,
                       time=ep.time[:end], hold=hold, reward=ep.reward[:end], success_row=ep.success_row[:end])

    def _problem(self, states: np.ndarray) -> str:
        data = self.env.data
        warned = [mujoco.mjtWarning(i).name for i, w in enumerate(data.warning) if w.number > 0]
        if warned:
            return "MuJoCo warning " + ",".join(warned)
        if not np.isfinite(states).all():
            return "non-finite simulator state"
        return ""
