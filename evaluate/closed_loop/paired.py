"""Paired planners in the closed-loop evaluation: MPPI with the dynamics of a checkpoint that has
no reward, value and policy heads and those of another (the TAWM paper's Appendix D: an MTS3 run
beside a fixed-Δt TD-MPC2 one, ``--mts3 PATH --mts3-value TDMPC2_PATH``), on the checkpoint's
Δt_train grid or by the authors' own protocol (``--mts3-protocol authors``); how each plans is
``tawm_models.loaded.planning.pairing``'s, the difference in docs/evaluation.md.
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
from tawm_models.loaded.planning import pairing


def read_paired(label: str | None, path: Path, value, entry_type):
    """The ModelEntry (``entry_type``) of a checkpoint without heads planned with ``value``'s."""
    from tawm_models.loaded.describe import describe

    if not path.exists():
        raise UserError(f"MTS3 model {path} not found: train one with python -m tawm_models.train --model mts3")
    d = describe(path)
    if d.plans_alone:
        raise UserError(f"{d.file} is a {d.kind!r} checkpoint with its own heads: give it to --models")
    if d.task != value.task:
        raise UserError(f"{d.file} was trained on {d.task}, --mts3-value {value.path} on {value.task}: "
                        "pair models of one task")
    sha = hashlib.sha256((file_sha256(d.file) + value.sha256).encode()).hexdigest()  # the pair identifies the planner
    return entry_type(label or d.label, d.file, sha, d.task, False, d.train_dt, d.dt_range, float(d.physics_dt),
                      str(value.path), d.window)


def paired_specs(m, cfg, control_dt: float, plan) -> list[tuple[ControllerSpec, None]]:
    """MPPI with the paired planner (its policy is the heads' model's: that one's own rows)."""
    if "mppi" not in cfg.controllers:
        return []
    how = pairing(cfg.mts3_protocol, m.window)
    spec = ControllerSpec("mppi", m.label, str(m.path), how.mode, value_checkpoint=m.value)
    (mode,) = fixed_modes(control_dt, m.train_dt, how.rule, direct=False)
    if not mode.exact:
        plan.notes[f"{spec.label}|{control_dt * 1e3:.6g}"] = (
            f"Δt is not a multiple of MTS3's train Δt {format_ms(m.train_dt)}: {mode.applications} applications")
    return [(spec, None)]


def paired_cell(cell, m, cfg):
    """``cell`` as the pairing runs it: its warm-up steps, MPPI with or without policy trajectories."""
    how = pairing(cfg.mts3_protocol, m.window)
    mppi = cell.mppi if how.policy_trajectories else replace(cell.mppi, num_pi_trajs=0)
    return replace(cell, warmup=how.warmup, mppi=mppi)


def check_paired_value(cfg, value) -> None:
    if pairing(cfg.mts3_protocol, 0).fixed_heads and value.time_aware:
        raise UserError(f"--mts3-protocol {cfg.mts3_protocol} plans with a fixed-Δt TD-MPC2 model; --mts3-value "
                        f"{value.path} is time-aware: pass a python -m tawm_models.train --model fixed run")


def check_paired_args(cfg) -> None:
    if cfg.mts3_protocol == "authors" and cfg.protocol != "tawm-paper":
        raise UserError("--mts3-protocol authors runs on the authors' stepping: add --protocol tawm-paper")
    if cfg.mts3 and not cfg.mts3_value:
        raise UserError("an MTS3 planner needs a TD-MPC2 checkpoint for its reward, value and policy: pass "
                        "--mts3-value PATH (a fixed-Δt run, as the paper's Appendix D)")
    if cfg.mts3_value and not cfg.mts3:
        raise UserError("--mts3-value is the TD-MPC2 checkpoint of an MTS3 planner: pass --mts3 PATH too, or drop it")
