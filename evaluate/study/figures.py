"""The study's figures: error and success against Δt (with the authors' logs), learning curves."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from evaluate.common.plotting import plt, save


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def _colours(variants) -> dict[str, tuple]:
    """One colour per variant across every panel of a figure (a dozen variants: tab10 would repeat)."""
    return dict(zip(sorted(set(variants)), plt.cm.tab20.colors * 2, strict=False))


def _lines(ax, df: pd.DataFrame, ylabel: str, colours: dict[str, tuple] | None = None) -> None:
    colours = colours or _colours(df.variant)
    for variant, g in df.groupby("variant"):
        g = g.sort_values("dt_ms")
        ax.plot(g.dt_ms, g.value, marker="o", label=variant, color=colours[variant])
        ax.fill_between(g.dt_ms, g.ci_low, g.ci_high, color=colours[variant], alpha=0.15)
    ax.set_xscale("log")
    ticks = sorted(df.dt_ms.astype(float).unique())
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.minorticks_off()
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def error_vs_dt(error: pd.DataFrame, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    if len(error):
        _lines(ax, error, "one-step frame RMSE (train-std units)")
        if (error.value > 0).all():  # errors span decades (the references at 1 ms to tawm-authors): log
            ax.set_yscale("log")
    ax.set_xlabel("control period Δt (ms)")
    ax.set_title("Held-out prediction error (fixed-Δt models at their better mode)")
    _legend(ax)
    return save(fig, path)


def success_vs_dt(success: pd.DataFrame, paper: pd.DataFrame, path: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    colours = _colours(success.variant) if len(success) else {}
    for ax, protocol in zip(axes, ("ours", "tawm-paper"), strict=True):
        sel = success[success.protocol == protocol] if len(success) else success
        if len(sel):
            _lines(ax, sel, "success at any step", colours)
        if protocol == "tawm-paper" and len(paper):
            for model, g in paper.groupby("model"):
                ax.plot(g.paper_dt_ms, g.authors, ls="--", color="grey", alpha=0.7)
                ax.annotate(f"authors: {model}", (g.paper_dt_ms.iloc[-1], g.authors.iloc[-1]), fontsize=6, color="grey")
        ax.set_xlabel("the paper's Δt (ms; agent step 10·Δt)" if protocol == "tawm-paper" else "control period Δt (ms)")
        ax.set_title(f"protocol {protocol}" + (" (grey: the authors' logs, success at the last step)"
                                                 if protocol == "tawm-paper" else ""), fontsize=9)
        _legend(ax)
    return save(fig, path)


def learning_curves(curves: pd.DataFrame, path: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for ax, (metric, label) in zip(axes, (("one_step_error", "held-out one-step error"),
                                          ("success_any", "success at any step")), strict=True):
        sel = curves[curves.metric == metric] if len(curves) else curves
        for variant, g in sel.groupby("variant"):
            g = g.sort_values("update")
            line, = ax.plot(g["update"], g.value, marker="o", label=variant)
            ax.fill_between(g["update"], g.ci_low, g.ci_high, color=line.get_color(), alpha=0.15)
        ax.set_xlabel("updates")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        _legend(ax)
    return save(fig, path)
