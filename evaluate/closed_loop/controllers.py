"""Controllers of the closed-loop evaluation: MPPI with a model, the policy prior alone, the
scripted expert (ceiling) and uniform random actions (floor).

Every controller acts for a batch of E environments at once: ``act(obs (E, 39), control_dt)``
returns (E, 4) actions and sets ``latency_s`` (wall time of that call, all environments).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from tawm_data.common.units import format_ms
from tawm_data.recording.policies import Expert
from tawm_models.loaded.planning import keeps_history, load_planner
from tawm_models.planner import MPPI, MPPIConfig, act_with_policy

KINDS = ("mppi", "policy", "expert", "random")


@dataclass(frozen=True)
class ControllerSpec:
    """What acts: a kind and, for model controllers, the model (label, checkpoint, mode)."""

    kind: str
    model: str = ""
    """The model's label (several checkpoints may share one: their training seeds)."""
    checkpoint: str = ""
    mode: str = ""
    """time-aware, or a fixed-Δt model's direct / adjusted planning mode."""
    plan_dt: float | None = None
    """MPPI's planning step when it differs from the control period (time-aware only)."""
    value_checkpoint: str = ""
    """A paired planner's: the checkpoint whose reward, value and policy it plans with."""
    adjust: str = ""
    """A fixed-Δt model's adjusted-mode rule when not round (ceil: the authors')."""

    @property
    def label(self) -> str:
        if self.kind in ("expert", "random"):
            return self.kind
        name = f"{self.kind} {self.model}"
        if self.kind == "mppi" and self.mode in ("direct", "adjusted"):
            name += f" ({self.mode}{', ' + self.adjust if self.adjust and self.mode == 'adjusted' else ''})"
        if self.plan_dt is not None:
            name += f" plan {format_ms(self.plan_dt)}"
        return name


class MPPIController:
    """MPPI with a planning model. A model that keeps its own history (a paired planner) is told
    the action each environment then holds for the control period (``commit``)."""

    def __init__(self, model, cfg: MPPIConfig, n_envs: int, seed: int, device: torch.device,
                 plan_dt: float | None) -> None:
        self.planner = MPPI(model, cfg, n_envs, seed, device, plan_dt)
        self.commit = getattr(model, "commit", None)
        self.device, self.latency_s = device, float("nan")

    def warm_up(self, observations: list, actions: list) -> None:
        """Hand a history-keeping model the episode's warm-up (a pairing's that has one)."""
        self.planner.model.warm_up(observations, actions)

    def act(self, obs: np.ndarray, control_dt: float) -> np.ndarray:
        action = self.planner.plan(torch.as_tensor(obs, dtype=torch.float32, device=self.device), control_dt)
        self.latency_s = self.planner.last_latency_s
        if self.commit is not None:
            self.commit(action, control_dt)
        return action.cpu().numpy().astype(np.float64)


class PolicyController:
    """The policy prior's mean action (TD-MPC2's eval mode without planning)."""

    def __init__(self, model, device: torch.device) -> None:
        self.model, self.device, self.latency_s = model, device, float("nan")

    def act(self, obs: np.ndarray, control_dt: float) -> np.ndarray:
        start = time.perf_counter()
        action = act_with_policy(self.model, torch.as_tensor(obs, dtype=torch.float32, device=self.device), control_dt)
        out = action.cpu().numpy().astype(np.float64)
        self.latency_s = time.perf_counter() - start
        return out


class ExpertController:
    """Meta-World's scripted policy for the task, on each environment's observation."""

    def __init__(self, task: str) -> None:
        self.expert, self.latency_s = Expert(task), float("nan")

    def act(self, obs: np.ndarray, control_dt: float) -> np.ndarray:
        start = time.perf_counter()
        out = np.stack([self.expert.act(o, control_dt) for o in obs])
        self.latency_s = time.perf_counter() - start
        return np.clip(out, -1.0, 1.0)


class RandomController:
    """Independent uniform actions on [-1, 1]^4 every agent step."""

    def __init__(self, seed: int) -> None:
        self.rng, self.latency_s = np.random.default_rng(seed), float("nan")

    def act(self, obs: np.ndarray, control_dt: float) -> np.ndarray:
        start = time.perf_counter()
        out = self.rng.uniform(-1.0, 1.0, size=(len(obs), 4))
        self.latency_s = time.perf_counter() - start
        return out


def build_controller(spec: ControllerSpec, task: str, n_envs: int, seed: int, device: torch.device,
                     mppi: MPPIConfig):
    """The controller of ``spec`` for ``n_envs`` environments of ``task``."""
    if spec.kind == "expert":
        return ExpertController(task)
    if spec.kind == "random":
        return RandomController(seed)
    if keeps_history(spec.mode):  # one model per cell
        model = load_planner(spec.checkpoint, str(device), spec.mode, value_checkpoint=spec.value_checkpoint,
                             n_envs=n_envs)
        return MPPIController(model, mppi, n_envs, seed, device, spec.plan_dt)
    model = _planning_model(spec.checkpoint, str(device), spec.mode, spec.adjust or "round")
    if spec.kind == "policy":
        return PolicyController(model, device)
    return MPPIController(model, mppi, n_envs, seed, device, spec.plan_dt)


_MODELS: dict[tuple, object] = {}


def _planning_model(checkpoint: str, device: str, mode: str, adjust: str = "round"):
    """This process's planning model of a checkpoint file, loaded once (a TD-MPC2 model keeps no
    state between plans, so cells may share it)."""
    import os

    stat = os.stat(checkpoint)
    key = (checkpoint, device, mode, adjust, stat.st_mtime_ns, stat.st_size)
    if key not in _MODELS:
        _MODELS[key] = load_planner(checkpoint, device, mode, adjust)
    return _MODELS[key]
