"""Writes a closed-loop run's tables, figure, summary and provenance from its finished cells."""

from __future__ import annotations

from dataclasses import asdict

from evaluate.closed_loop.plots import plot_success
from evaluate.closed_loop.report import episode_table, markdown_summary, summarize
from evaluate.common.outputs import write_provenance, write_table
from tawm_data.common.units import format_ms


def _with_aliases(plan, results: list[dict]) -> list[dict]:
    """Results plus, for each alias, its source cell's episodes under the alias's identity."""
    by_id = {r["cell_id"]: r for r in results}
    out = list(results)
    for alias, source in plan.aliases:
        src = by_id[source.cell_id]
        out.append({**src, "cell_id": alias.cell_id, "cell": alias.identity()})
    return out


def _length(cfg) -> str:
    return f"max({cfg.decisions} decisions, {cfg.episode_length:g} s)" if cfg.decisions else f"{cfg.episode_length:g} s"


def settings_line(cfg, plan) -> str:
    m = cfg.mppi
    if cfg.protocol == "tawm-paper":
        previous = ("Meta-World's previous frame" if cfg.paper_previous_frame == "metaworld"
                    else "the previous agent step's frame")
        proto = f"protocol tawm-paper ({cfg.paper_steps} agent steps, success read at the last, {previous})"
    else:
        proto = f"protocol ours (h = {format_ms(plan.physics_dt)}, episodes of {_length(cfg)})"
    line = f"{proto}; {cfg.episodes} episodes × {len(cfg.seeds)} seed(s) per cell"
    if "mppi" not in cfg.controllers:  # the MPPI settings would describe nothing that ran
        return line + "."
    return (f"{line}; MPPI {m.iterations} iterations × {m.num_samples} samples ({m.num_pi_trajs} from the policy), "
            f"{m.num_elites} elites, horizon {m.horizon}, temperature {m.temperature}, std [{m.min_std}, {m.max_std}]"
            f"{f', prior-coef {m.prior_coef:g}' if m.prior_coef else ''}{', prior mean trajectory' if m.prior_mean_traj else ''}.")


def write_outputs(cfg, plan, results: list[dict], skipped: int) -> dict:
    out = cfg.out
    out.mkdir(parents=True, exist_ok=True)
    results = _with_aliases(plan, results)
    episodes = episode_table(results, cfg.last_k)
    table = summarize(episodes, results, plan.notes)
    paths = {"csv": out / "closed_loop.csv", "parquet": out / "closed_loop.parquet",
             "episodes_csv": out / "episodes.csv", "episodes_parquet": out / "episodes.parquet",
             "figure": out / "success_vs_dt.png", "summary": out / "summary.md", "provenance": out / "provenance.json"}
    write_table(table, out / "closed_loop")
    write_table(episodes, out / "episodes")
    marks = {m.label: (m.dt_range[0] * 1e3, m.dt_range[1] * 1e3) for m in plan.models}
    plot_success(table, paths["figure"], marks)
    paths["summary"].write_text(markdown_summary(table, settings_line(cfg, plan)))
    models = [{**asdict(m), "path": str(m.path)} for m in plan.models]
    write_provenance(paths["provenance"], cfg, models=models, cells=len(results),
                     wall_s=sum(r["wall_s"] for r in results))
    return {**paths, "cells": len(results), "skipped": skipped}
