"""Behaviour policies for recording: random (white and correlated), expert, medium.

Each is seeded per episode and asked for an action at each hold boundary, given the hold's
duration and the 39-D observation with the frame 12.5 ms earlier (the scripted policies' period).
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from tawm_data.common.errors import UserError

CALIBRATION_TABLE = Path(__file__).with_name("medium_calibration.json")
KINDS = ("random", "random-ou", "expert", "medium")
"""Behaviours the recorder knows; ``meta/policy`` stores the docs/design.md kind (random-ou is random)."""


class Policy(Protocol):
    needs_obs: bool

    def act(self, obs: np.ndarray, hold_dt: float) -> np.ndarray: ...


class UniformRandom:
    """Independent uniform actions on [-1, 1]^4, one per hold."""

    needs_obs = False

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def act(self, obs: np.ndarray, hold_dt: float) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=4)


class OrnsteinUhlenbeck:
    """Temporally correlated random actions: an OU process sampled exactly at hold boundaries,
    so its statistics do not depend on the hold schedule."""

    needs_obs = False

    def __init__(self, rng: np.random.Generator, tau: float = 0.25, sigma: float = 0.8) -> None:
        self.rng, self.tau, self.sigma = rng, tau, sigma
        self.x = rng.normal(0.0, sigma, size=4)

    def act(self, obs: np.ndarray, hold_dt: float) -> np.ndarray:
        decay = math.exp(-hold_dt / self.tau)
        self.x = self.x * decay + self.sigma * math.sqrt(1.0 - decay**2) * self.rng.normal(size=4)
        return np.clip(self.x, -1.0, 1.0)


NATIVE_DT = 0.0125
"""Meta-World's control period: the scripted policies' gains assume one decision per 12.5 ms."""


@dataclass(frozen=True)
class LongHold:
    """How the expert adapts a scripted policy to holds longer than 12.5 ms (docs/decisions.md)."""

    fraction: float = 0.5
    """Share of the gap to the waypoint the hand target may cover in one hold."""
    max_move: float = np.inf
    """Farthest the hand target may move in one hold, metres per axis."""
    open_while_descending: bool = False
    """Keep the gripper open while the hand descends onto its waypoint (it would close above the object)."""


LONG_HOLD = {
    "lever-pull-v3": LongHold(fraction=0.3),
    "handle-pull-v3": LongHold(fraction=0.8, max_move=0.02),
    "sweep-into-v3": LongHold(open_while_descending=True),
}
"""Per-task settings where the default one fails at long periods; others take LongHold()."""
LONG_HOLD_ABOVE = 0.05
"""Holds longer than this (s) take the per-task settings; shorter ones LongHold()."""


class Expert:
    """Meta-World's scripted policy for the task, made hold-aware: in a hold longer than 12.5 ms
    each axis is clipped to cover at most a share of the gap to the waypoint (:class:`LongHold`);
    a policy without ``_desired_pos`` is scaled by 12.5 ms / hold instead."""

    needs_obs = True

    def __init__(self, task: str) -> None:
        from metaworld.policies import ENV_POLICY_MAP

        if task not in ENV_POLICY_MAP:
            raise UserError(f"Meta-World has no scripted expert for {task!r}; use --policy random")
        self.policy = ENV_POLICY_MAP[task]()
        self.long_hold = LONG_HOLD.get(task, LongHold())

    def act(self, obs: np.ndarray, hold_dt: float) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the scripted policies warn on every clipped gain
            action = np.asarray(self.policy.get_action(obs), dtype=np.float64)
            if hold_dt <= NATIVE_DT + 1e-12:
                return action
            if not hasattr(self.policy, "_desired_pos"):
                action[:3] *= NATIVE_DT / hold_dt
                return action
            parsed = self.policy._parse_obs(obs)
            hand = np.asarray(parsed["hand_pos"], dtype=np.float64)
            gap = np.abs(np.broadcast_to(self.policy._desired_pos(parsed), hand.shape) - hand)
            settings = self.long_hold if hold_dt > LONG_HOLD_ABOVE + 1e-12 else LongHold()
            reach = np.minimum(gap * settings.fraction, settings.max_move) * 100 * NATIVE_DT / hold_dt
            action[:3] = np.clip(action[:3], -reach, reach)
            if settings.open_while_descending and gap[2] > 0.02 and np.linalg.norm(gap[:2]) < 0.04:
                action[3] = -1.0  # fingers close within a long hold, before the hand is down
            return action


@dataclass(frozen=True)
class MediumRecipe:
    """A medium behaviour: the expert plus noise of std ``noise``, and with probability
    ``p_random`` per hold a uniform random segment of ``segment_s`` s (``tawm_data.calibrate``)."""

    noise: float = 0.3
    p_random: float = 0.05
    segment_s: float = 0.25
    source: str = "uncalibrated default"


class Medium:
    """The expert degraded by calibrated noise and random segments (see :class:`MediumRecipe`)."""

    needs_obs = True

    def __init__(self, task: str, rng: np.random.Generator, recipe: MediumRecipe) -> None:
        self.expert, self.rng, self.recipe = Expert(task), rng, recipe
        self.random_left = 0.0

    def act(self, obs: np.ndarray, hold_dt: float) -> np.ndarray:
        r = self.recipe
        if self.random_left <= 0.0 and self.rng.random() < r.p_random:
            self.random_left = r.segment_s
        if self.random_left > 0.0:
            self.random_left -= hold_dt
            return self.rng.uniform(-1.0, 1.0, size=4)
        return self.expert.act(obs, hold_dt) + self.rng.normal(0.0, r.noise, size=4)


def medium_recipe(task: str) -> MediumRecipe:
    """The calibrated recipe for ``task`` from the packaged table, or the default."""
    table = json.loads(CALIBRATION_TABLE.read_text())
    entry = table.get("tasks", {}).get(task)
    if entry is None:
        return MediumRecipe()
    return MediumRecipe(
        noise=entry["noise"], p_random=entry["p_random"], segment_s=entry["segment_s"],
        source=f"calibrated: {entry['measured_success']:.0%} success over {entry['episodes']} episodes",
    )


def checkpoint_policy(spec: str) -> Policy:
    """``checkpoint:PATH``: a trained model's policy, found through the ``tawm.policies`` entry
    point (tawm_models provides it), so this package never imports the model packages."""
    from importlib.metadata import entry_points

    path = Path(spec.partition(":")[2])
    if not path.exists():
        raise UserError(f"--policy {spec}: {path} does not exist; give a checkpoint or run folder of python -m tawm_models.train")
    found = entry_points(group="tawm.policies", name="checkpoint")
    if not found:
        raise UserError("--policy checkpoint:PATH needs tawm_models installed (pip install -e .)")
    return next(iter(found)).load()(path)


def make_policy(kind: str, task: str, rng: np.random.Generator, recipe: MediumRecipe | None = None) -> Policy:
    if kind.startswith("checkpoint:"):
        return checkpoint_policy(kind)
    if kind == "random":
        return UniformRandom(rng)
    if kind == "random-ou":
        return OrnsteinUhlenbeck(rng)
    if kind == "expert":
        return Expert(task)
    if kind == "medium":
        return Medium(task, rng, recipe or medium_recipe(task))
    raise UserError(f"unknown policy {kind!r}: use one of {', '.join(KINDS)}, checkpoint:PATH or mix")


def design_kind(kind: str) -> str:
    """The docs/design.md §4 behaviour kind stored in ``meta/policy`` (``checkpoint:<name>``)."""
    if kind.startswith("checkpoint:"):
        path = Path(kind.partition(":")[2])
        return f"checkpoint:{path.stem if path.suffix == '.pt' else path.name}"
    return "random" if kind.startswith("random") else kind
