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
    ax.set_xlabel("control period (ms)")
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
                ax.plot(g.paper_dt_ms, g.authors_our_tasks, ls="--", color="grey", alpha=0.7)
                ax.annotate(f"authors: {model}", (g.paper_dt_ms.iloc[-1], g.authors_our_tasks.iloc[-1]), fontsize=6,
                            color="grey")
        ax.set_xlabel("paper Δt (ms; control period = 10 × paper Δt)" if protocol == "tawm-paper"
                      else "control period (ms)")
        ax.set_title(("the authors' stepping (grey: their logs over our tasks, success at the last step)"
                      if protocol == "tawm-paper" else "our stepping"), fontsize=9)
        _legend(ax)
    return save(fig, path)


def learning_curves(curves: pd.DataFrame, path: Path, error_ms: float, success_ms: float) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for ax, (metric, label) in zip(axes, (("one_step_error", f"held-out one-step error at {error_ms:g} ms"),
                                          ("success_any", f"success at any step at {success_ms:g} ms")), strict=True):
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


def _band(ax, g: pd.DataFrame, label: str, colour: str) -> None:
    """A reference (expert, random) as a band: its 95 % interval across control periods."""
    g = g.sort_values("dt_ms")
    ax.fill_between(g.dt_ms, g.ci_low.fillna(g.value), g.ci_high.fillna(g.value), color=colour, alpha=0.2,
                    label=f"{label} (95 % interval)")


def overview(success: pd.DataFrame, paper: pd.DataFrame, profile, path: Path) -> Path:
    """The first screen's figure: success (any step) against control period, log axis; our stepping
    solid, the authors' dashed at its control period (10 × paper Δt); expert and random as bands;
    the primary and the profile's baselines only."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    shown = [profile.primary, *(v.name for v in profile.variants if v.role == "baseline")]
    colours = dict(zip(shown, ["black", *plt.cm.tab10.colors], strict=False))
    sel = success.assign(period=success.dt_ms.astype(float) * (success.protocol == "tawm-paper").map({True: 10, False: 1})) \
        if len(success) else success
    ticks = set()
    for (variant, protocol), g in (sel.groupby(["variant", "protocol"]) if len(sel) else []):
        g = g.sort_values("period")
        ticks |= set(g.period)
        if variant in ("expert", "random") and protocol == "ours":
            _band(ax, g.assign(dt_ms=g.period), variant, "green" if variant == "expert" else "red")
        elif variant in colours:
            ours = protocol == "ours"
            ax.plot(g.period, g.value, marker="o" if ours else "s", ls="-" if ours else "--", color=colours[variant],
                    lw=2.2 if variant == profile.primary else 1.2,
                    label=f"{variant}, " + ("our stepping" if ours else "authors' stepping"))
    ax.set_xscale("log")
    if ticks:
        ax.set_xticks(sorted(ticks), [f"{t:g}" for t in sorted(ticks)])
    ax.minorticks_off()
    ax.set_xlabel("control period (ms); the authors' stepping at 10 × paper Δt")
    ax.set_ylabel("success at any step")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title("Success against control period (points: mean over tasks and training seeds)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return save(fig, path)
