"""MTS3 planners in the closed-loop evaluation (the TAWM paper's Appendix D).

MPPI with an MTS3 checkpoint's dynamics and a TD-MPC2 checkpoint's reward, value and policy
(``--mts3 PATH --mts3-value TDMPC2_PATH``), or the authors' own protocol (``--mts3-protocol
authors``); the difference is in docs/evaluation.md.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

from evaluate.closed_loop.cells import file_sha256
from evaluate.closed_loop.controllers import ControllerSpec
from tawm_data.common.errors import UserError
from tawm_data.common.units import format_ms
from tawm_models.loaded.periods import fixed_modes


def read_mts3(label: str | None, path: Path, value, entry_type):
    """The ModelEntry (``entry_type``) of an MTS3 checkpoint planned with ``value``'s heads."""
    from tawm_models.loaded.describe import describe

    if not path.exists():
        raise UserError(f"MTS3 model {path} not found: train one with python -m tawm_models.train --model mts3")
    d = describe(path)
    if d.plans_alone:
        raise UserError(f"{d.file} is a {d.kind!r} checkpoint, not MTS3: give TD-MPC2 models to --models")
    if d.task != value.task:
        raise UserError(f"MTS3 {d.file} was trained on {d.task}, --mts3-value {value.path} on {value.task}: "
                        "pair models of one task")
    sha = hashlib.sha256((file_sha256(d.file) + value.sha256).encode()).hexdigest()  # the pair identifies the planner
    return entry_type(label or d.label, d.file, sha, d.task, False, d.train_dt, d.dt_range, float(d.physics_dt),
                      str(value.path), d.window)


def mts3_specs(m, cfg, control_dt: float, plan) -> list[tuple[ControllerSpec, None]]:
    """MPPI with the MTS3 planner (its policy is the TD-MPC2 model's: that one's own rows)."""
    if "mppi" not in cfg.controllers:
        return []
    authors = cfg.mts3_protocol == "authors"
    spec = ControllerSpec("mppi", m.label, str(m.path), "mts3-authors" if authors else "mts3", value_checkpoint=m.value)
    (mode,) = fixed_modes(control_dt, m.train_dt, "ceil" if authors else "round", direct=False)
    if not mode.exact:
        plan.notes[f"{spec.label}|{control_dt * 1e3:.6g}"] = (
            f"Δt is not a multiple of MTS3's train Δt {format_ms(m.train_dt)}: {mode.applications} applications")
    return [(spec, None)]


def authors_cell(cell, m):
    """A cell of the authors' MTS3 protocol: 2·H warm-up steps, MPPI without policy trajectories."""
    return replace(cell, warmup=2 * m.window, mppi=replace(cell.mppi, num_pi_trajs=0))


def check_mts3_value(cfg, value) -> None:
    if cfg.mts3_protocol == "authors" and value.time_aware:
        raise UserError(f"--mts3-protocol authors plans with a fixed-Δt TD-MPC2 model; --mts3-value {value.path} is "
                        "time-aware: pass a python -m tawm_models.train --model fixed run")


def check_mts3_args(cfg) -> None:
    if cfg.mts3_protocol == "authors" and cfg.protocol != "tawm-paper":
        raise UserError("--mts3-protocol authors runs on the authors' stepping: add --protocol tawm-paper")
    if cfg.mts3 and not cfg.mts3_value:
        raise UserError("an MTS3 planner needs a TD-MPC2 checkpoint for its reward, value and policy: pass "
                        "--mts3-value PATH (a fixed-Δt run, as the paper's Appendix D)")
    if cfg.mts3_value and not cfg.mts3:
        raise UserError("--mts3-value is the TD-MPC2 checkpoint of an MTS3 planner: pass --mts3 PATH too, or drop it")
