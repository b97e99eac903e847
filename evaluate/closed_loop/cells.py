"""The unit of work of the closed-loop evaluation: one cell = one controller on one task at one Δt
with one evaluation seed, its episodes run side by side (one batched controller call per agent
step for all of them). A cell's result depends only on its identity, never on the worker.

Finished cells are files ``cells/<id>.json`` written atomically, so an interrupted run resumes
by skipping them.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from evaluate.closed_loop.controllers import ControllerSpec, build_controller
from tawm_data.common.units import format_ms
from tawm_data.recording.jobs import episode_seed
from tawm_models.device import resolve_device
from tawm_models.planner import MPPIConfig


@dataclass(frozen=True)
class Cell:
    """Everything that determines one cell's episodes."""

    controller: ControllerSpec
    task: str
    protocol: str
    """ours (docs/design.md) or tawm-paper (the authors' stepping)."""
    dt: float
    """The protocol's Δt: the control period (ours) or the paper's Δt (tawm-paper), seconds."""
    seed: int
    """Evaluation seed: episode layouts and the controller's randomness."""
    episodes: int
    physics_dt: float
    episode_length: float
    paper_steps: int
    mppi: MPPIConfig
    checkpoint_sha256: str = ""
    device: str = "cpu"
    threads: int = 1
    warmup: int = 0
    """Zero-action steps at the default Δt before the episode (tawm-paper; a paired planner's pairing)."""
    previous_frame: str = "metaworld"
    """tawm-paper's previous frame: Meta-World's (one native step earlier) or agent-step (the stores')."""

    def identity(self) -> dict:
        """The fields that determine the result (device and threads do not)."""
        d = asdict(self)
        d.pop("device"), d.pop("threads")
        if not self.warmup:
            d.pop("warmup")  # cells from before the option keep their ids
        if self.previous_frame == "metaworld":
            d.pop("previous_frame")  # likewise
        d["controller"].pop("checkpoint")  # the file's hash identifies the model, not its path
        d["controller"].pop("value_checkpoint")  # likewise (a paired cell's hash covers both files)
        if not d["controller"]["adjust"]:
            d["controller"].pop("adjust")  # cells from before the option keep their ids
        if self.controller.kind not in ("mppi",):
            d.pop("mppi")
        return d

    @property
    def cell_id(self) -> str:
        digest = hashlib.sha256(json.dumps(self.identity(), sort_keys=True).encode()).hexdigest()[:10]
        slug = re.sub(r"[^A-Za-z0-9.]+", "-", self.controller.label).strip("-")
        return f"{self.task}_{self.protocol}_{format_ms(self.dt)}_{slug}_seed{self.seed}_{digest}"

    def env_kwargs(self) -> dict:
        """The arguments of the cell's Gymnasium env (tawm_data.envs), times in seconds."""
        if self.protocol == "tawm-paper":
            return {"task": self.task, "paper_dt": self.dt, "n_steps": self.paper_steps, "warmup": self.warmup,
                    "previous_frame": self.previous_frame}
        return {"task": self.task, "dt": self.dt, "physics_dt": self.physics_dt, "duration": self.episode_length}


_ENVS: dict[str, list] = {}


def cell_envs(cell: Cell) -> list:
    """The cell's Gymnasium envs, on this process's Meta-World envs of the task (built once:
    ``reset(seed=)`` rebuilds an episode from its seed alone, whatever the env ran before)."""
    from tawm_data.envs.ours import TawmEnv
    from tawm_data.envs.paper import PaperEnv
    from tawm_data.recording.tasks import make_env

    pool = _ENVS.setdefault(cell.task, [])
    while len(pool) < cell.episodes:
        pool.append(make_env(cell.task))
    cls = PaperEnv if cell.protocol == "tawm-paper" else TawmEnv
    return [cls(**cell.env_kwargs(), metaworld_env=env) for env in pool[: cell.episodes]]


def run_cell(cell: Cell) -> dict:
    """Run a cell's episodes in lockstep; returns its record (runs in a worker)."""
    threads = torch.get_num_threads()
    if cell.threads:
        torch.set_num_threads(cell.threads)
    try:
        return _run(cell)
    finally:
        torch.set_num_threads(threads)


def _run(cell: Cell) -> dict:
    start = time.perf_counter()
    envs = cell_envs(cell)
    E, n_steps, control_dt = len(envs), envs[0].n_steps, envs[0].control_dt
    # Episode i's layout is a function of (task, seed, i) alone: every controller and Δt meets it.
    obs = np.stack([env.reset(seed=episode_seed(cell.seed, cell.task, i))[0] for i, env in enumerate(envs)])
    device = resolve_device(cell.device)
    controller = build_controller(cell.controller, cell.task, E, cell.seed, device, cell.mppi)
    if cell.warmup and hasattr(controller, "warm_up"):  # the model's history starts with the warm-up
        controller.warm_up([env.warmup_obs for env in envs], [env.warmup_act for env in envs])
    returns, first = np.zeros(E), np.full(E, np.nan)
    success_any, success = np.zeros(E, bool), np.zeros(E, bool)
    trace = np.zeros((E, n_steps), bool)  # success after every agent step (for the last-k metric)
    latency = np.empty(n_steps)
    for step in range(n_steps):
        actions = controller.act(obs, control_dt)
        latency[step] = controller.latency_s
        for i, env in enumerate(envs):
            obs[i], reward, _, _, info = env.step(actions[i])
            success[i] = info["success"]
            returns[i] += reward
            if success[i] and not success_any[i]:
                first[i] = (step + 1) * control_dt
            success_any[i] |= success[i]
        trace[:, step] = success
    episodes = [{"episode": i, "success_any": bool(success_any[i]), "success_final": bool(success[i]),
                 "return": float(returns[i]), "mean_reward": float(returns[i] / n_steps),
                 "time_to_success_s": None if np.isnan(first[i]) else float(first[i]),
                 "steps": n_steps, "sim_s": float(envs[i].time),
                 "success_trace": "".join("1" if s else "0" for s in trace[i])} for i in range(E)]
    return {"cell_id": cell.cell_id, "cell": cell.identity(), "control_dt": control_dt, "n_envs": E,
            "episodes": episodes, "latency_s": latency.tolist(), "wall_s": time.perf_counter() - start}


def write_result(folder: Path, result: dict) -> Path:
    """Write a finished cell atomically (a kill never leaves a half-written cell file)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{result['cell_id']}.json"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(result))
    os.replace(tmp, path)
    return path


def read_results(folder: Path, ids: set[str]) -> dict[str, dict]:
    """The finished cells among ``ids`` (unreadable files count as unfinished)."""
    out = {}
    for cid in ids:
        path = folder / f"{cid}.json"
        if path.is_file():
            try:
                out[cid] = json.loads(path.read_text())
            except json.JSONDecodeError:
                continue
    return out


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
