"""The report's sections beyond the three questions: the authors' logs beside ours, the two
steppings at the same control period, the ablations of the authors' configuration, what is missing."""

from __future__ import annotations

import numpy as np
import pandas as pd

from evaluate.study import answers, setup, tables
from evaluate.study.profiles import Profile


def wide(table: pd.DataFrame | None, variants: list[str], index: str = "model \\ control period") -> str:
    """Variants as rows, control periods as columns, each cell 'value [low, high]'."""
    if table is None or table.empty:
        return "(no rows)"
    sel = table[table.variant.isin(variants)]
    if sel.empty:
        return "(no rows)"
    cells = sel.assign(cell=[answers.fmt(r) for _, r in sel.iterrows()], col=[f"{d:g} ms" for d in sel.dt_ms])
    order = [f"{d:g} ms" for d in sorted(sel.dt_ms.unique())]
    out = cells.pivot_table(index="variant", columns="col", values="cell", aggfunc="first").reindex(columns=order)
    out = out.reindex([v for v in variants if v in out.index]).fillna("—")
    out.index.name = index
    return out.to_markdown()


SOURCES = {"authors_our_tasks": "authors, our tasks", "authors_nine_tasks": "authors, their nine tasks",
           "ours": "ours, last step", "ours_any_step": "ours, any step"}
"""The authors' table's rows, as the report names them."""


def paper_wide(paper: pd.DataFrame) -> str:
    """The authors' table: models and sources as rows, paper Δt (and its control period) as columns."""
    if paper.empty:
        return "(no rows)"
    sources = [c for c in ("authors_our_tasks", "authors_nine_tasks", "ours", "ours_any_step") if c in paper]
    long = paper.melt(id_vars=["model", "paper_dt_ms"], value_vars=sources, var_name="source")
    out = long.pivot_table(index=["model", "source"], columns="paper_dt_ms", values="value", aggfunc="first",
                           dropna=False).round(3)
    out.columns = [f"{c:g} ms ({10 * c:g} ms)" for c in out.columns]
    out = out.astype(object).where(out.notna(), "—").reset_index()
    out["source"] = out.source.map(SOURCES)
    out = out.rename(columns={"source": "source \\ paper Δt (control period)"})
    return out.to_markdown(index=False, disable_numparse=True)  # one alignment, whether a column has a "—"


def _at(ep: pd.DataFrame, protocol: str, dt: float) -> pd.DataFrame:
    col = "paper_dt_ms" if protocol == "tawm-paper" else "dt_ms"
    return ep[(ep.protocol == protocol) & np.isclose(ep[col].astype(float), dt)]


def protocol_check(episodes: pd.DataFrame, profile: Profile) -> pd.DataFrame:
    """Per task and model (primary, reference baseline, expert): success at any and at the last
    step and the median time to success, at the reference control period under our stepping and at
    its tenth (the same control period) under the authors'; and whether both planned with the same
    checkpoints."""
    cols = ["task", "variant", "stepping", "success_any", "success_last", "median_time_to_success_s", "episode_s",
            "episodes", "same_checkpoints"]
    if episodes.empty or "protocol" not in episodes:
        return pd.DataFrame(columns=cols)
    ep = episodes[episodes.final.astype(bool) & episodes.variant.isin([profile.primary, profile.reference_baseline,
                                                                        "expert"])]
    ep = ep[ep["mode"].fillna("") != "adjusted"]  # at its own 25 ms a fixed model's two modes are one controller
    ref = profile.reference_dt_ms
    both = {"ours": _at(ep, "ours", ref), "tawm-paper": _at(ep, "tawm-paper", ref / 10)}
    rows = []
    for (task, variant), _ in pd.concat(both.values()).groupby(["task", "variant"]):
        picked = {k: g[(g.task == task) & (g.variant == variant)] for k, g in both.items()}
        same = (len(picked["ours"]) and len(picked["tawm-paper"])
                and set(picked["ours"].checkpoint) == set(picked["tawm-paper"].checkpoint)) if "checkpoint" in ep else False
        for protocol, g in picked.items():
            if len(g):
                rows.append({"task": task, "variant": variant, "stepping": "ours" if protocol == "ours" else THEIRS,
                             "success_any": g.success_any.mean(), "success_last": g.success_final.mean(),
                             "median_time_to_success_s": g.time_to_success_s.astype(float).median(),
                             "episode_s": g.sim_s.mean() if "sim_s" in g else np.nan, "episodes": len(g),
                             "same_checkpoints": bool(same)})
    return pd.DataFrame(rows, columns=cols)


THEIRS = "authors'"
"""The stepping column's name for protocol tawm-paper."""


def protocol_sentence(check: pd.DataFrame, profile: Profile) -> str | None:
    """The task where the primary's success differs most between the two steppings, explained."""
    p = check[check.variant == profile.primary].pivot_table(index="task", columns="stepping",
                                                            values="success_any") if len(check) else None
    if p is None or not {"ours", THEIRS} <= set(p.columns):
        return None
    task = (p["ours"] - p[THEIRS]).abs().idxmax()
    row = check[check.task == task].set_index(["variant", "stepping"])

    def two(v: str, c: str) -> tuple[float, float]:
        return tuple(float(row[c].get((v, s), np.nan)) for s in ("ours", THEIRS))

    prim, ref = profile.primary, profile.reference_dt_ms
    same = bool(row.loc[prim].same_checkpoints.all())
    (a, b), (la, lb), (ea, eb), (ta, tb) = (two(prim, c) for c in ("success_any", "success_last", "episode_s",
                                                                   "median_time_to_success_s"))
    xa, xb = two("expert", "median_time_to_success_s")
    expert = f"; even the scripted expert needs {xa:.2f} s against {xb:.2f} s" if np.isfinite([xa, xb]).all() else ""
    h = _store_h_ms(profile)
    physics = (f"the physics runs at MuJoCo's 2.5 ms there and at the store's h = {h:g} ms under ours"
               if abs(h - 2.5) > 1e-9 else "the physics runs at 2.5 ms under both")
    model = ("Not the model: the same selected checkpoints plan under both" if same else
             "The model may differ too: the two steppings' cells planned with different checkpoint files")
    timing = (f"Successes come later, {ta:.2f} s against {tb:.2f} s (median over the successful episodes)"
              if np.isfinite([ta, tb]).all() else "No episode succeeds under one of them")
    return (f"On {task}, {prim}'s success at a {ref:g} ms control period is {a:.2f} under our stepping and {b:.2f} "
            f"under the authors' (paper Δt {ref / 10:g} ms). Not the metric: at the last step they are {la:.2f} and "
            f"{lb:.2f}. {model}, in episodes of {ea:.2f} s and {eb:.2f} s. {timing}{expert}. Besides Meta-World's own `env.step` and reset, the authors' stepping "
            f"differs in what the model meets (docs/design.md §7): {physics}, and the observation's previous frame is "
            "Meta-World's, 12.5 ms old, where the store's is one control period old. What each of these costs was "
            "measured beside the study: docs/decisions.md, \"The authors' stepping\".")


def _store_h_ms(profile: Profile) -> float:
    """The main store's physics step h, ms (the collector's default when the profile names none)."""
    from tawm_data.collect import CollectConfig
    from tawm_data.common.units import parse_time

    given = setup.arg(profile.collect_args, "--physics-dt")
    return 1e3 * (parse_time(given) if given else CollectConfig.physics_dt)


def ablation_table(profile: Profile, success: pd.DataFrame, error: pd.DataFrame, shifted: pd.DataFrame | None = None,
                   periods: tuple[float, ...] = (25.0, 100.0, 200.0, 500.0)) -> pd.DataFrame:
    """One row per ablation variant: what differs from the authors' configuration, success (our
    stepping, at any step) at ``periods`` and the one-step error at the reference control period,
    also with each dimension's mean error removed (``shifted``: a latent moved by a known offset
    reads out off by that offset: evaluate.prediction_error --offset-removed)."""
    variants = setup.ablations(profile)
    ref = next((v for v in profile.variants if v.name == profile.authors), None)
    if not variants or ref is None:
        return pd.DataFrame()
    ours = tables.success_under(success, "ours")
    err = tables.best_mode(error, True) if len(error) else error
    errors = {"one-step error": err}
    if shifted is not None and len(shifted):
        errors["one-step error, offset removed"] = tables.best_mode(shifted, True)
    rows = []
    for v in variants:
        row = {"variant": v.name, "differs from " + ref.name: setup.difference(v, ref, profile)}
        s = answers.series(ours, v.name)
        for d in periods:
            row[f"success, control period {d:g} ms"] = answers.fmt(s.get(round(d, 6))) if round(d, 6) in s else "—"
        for label, table in errors.items():
            e = answers.series(table, v.model_from or v.name).get(round(profile.reference_dt_ms, 6))
            row[f"{label}, control period {profile.reference_dt_ms:g} ms"] = answers.fmt(e) if e is not None else "—"
        rows.append(row)
    return pd.DataFrame(rows)


def missing_line(missing: dict[str, list[str]], success: pd.DataFrame, profile: Profile) -> str | None:
    """What a partial study lacks: unfinished cells per question, and variants with no success rows."""
    words = {"control": "closed-loop", "prediction": "prediction-error", "curves": "learning-curve",
             "paper": "authors'-stepping", "time_consistency": "time-consistency", "sizes": "store-size"}
    parts = [f"{len(v)} {words.get(k, k)} computation(s)" for k, v in missing.items() if v]
    seen = set(success.variant) if len(success) else set()
    absent = [v.name for v in profile.variants if v.closed_loop and v.name not in seen]
    if absent:
        parts.append("no closed-loop results yet for " + ", ".join(absent))
    if not parts:
        return None
    return ("**Missing** (this report is partial; what is shown rests on what finished, and every comparison uses "
            f"only the tasks and seeds both sides have): {'; '.join(parts)}. They are listed at the end.")


def recomputed_line(cells: pd.DataFrame) -> str | None:
    """Names the recorded cells that ran again here and did not give the record's values."""
    differ = cells.cell[cells.reproduced.eq(False)] if "reproduced" in cells else []
    if not len(differ):
        return None
    return ("**Recomputed differently**: " + ", ".join(f"`{n}`" for n in differ) + " ran again (the record keeps no "
            "checkpoints) and did not reproduce the recorded validation losses or checkpoint selection, so the "
            "cells recorded before it describe the first model and the cells run since then the second.")


def checkpoint_note(t: dict[str, pd.DataFrame], primary: str, ref: float) -> str:
    """Question 1's selected checkpoint against question 3's last one, for the primary's success."""
    curves, success = t["learning_curves"], t["success"]
    ours = tables.best_mode(success[success.protocol == "ours"], False) if "protocol" in success else success
    sel = curves[(curves.metric == tables.HEADLINE) & (curves.variant == primary)] if len(curves) else curves
    chosen = answers.series(ours, primary).get(round(ref, 6))
    text = ("The learning curves score every checkpoint in the closed loop (fewer episodes), without selection; "
            "questions 1 and 2 use the checkpoint selected on the validation seed.")
    if len(sel) and chosen is not None:
        last = sel.sort_values("update").iloc[-1]
        text += (f" So {primary}'s success at {ref:g} ms reads {answers.fmt(chosen)} at its selected checkpoint "
                 f"(question 1) and {answers.fmt(last)} at the last checkpoint, update {int(last['update']):,} "
                 "(the curve's end).")
    return text


def appendix_tables(t: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """The long tables the report links to (written as CSV beside it, published with it)."""
    sel, factors = t.get("selection", pd.DataFrame(columns=["chosen"])), t.get("factors", pd.DataFrame())
    return {**({"factors": factors} if len(factors) else {}),
            "success": t["success"], "one_step_error": t["one_step_error"], "error_ahead": t.get("error_ahead", pd.DataFrame()),
            "learning_curves": t["learning_curves"], "paper_comparison": t["paper"],
            "checkpoints": sel[sel.chosen] if len(sel) else sel, "selection": sel,
            "cells": t["cells"].drop(columns=["argv"], errors="ignore")}  # arguments: tables/cells.csv, the record




def size_points(profile: Profile) -> dict[str, tuple[str, int]]:
    """Question 3's curve over store size: each variant of it → (the model it repeats, training
    episodes); the model itself trains on its store's whole training split."""
    from tawm_models.config import TrainConfig

    subsets = [v for v in profile.variants if v.subset_of]
    by_name = {v.name: v for v in profile.variants}
    points = {v.name: (v.subset_of, int(setup.arg(v.train_args, "--train-episodes"))) for v in subsets}
    for base in {v.subset_of for v in subsets}:
        store = by_name[base].store
        args = profile.collect_args if store == "main" else profile.stores[store]
        points[base] = (base, round(TrainConfig.split_fractions[0] * int(setup.arg(args, "--episodes"))))
    return points


def size_models(profile: Profile) -> dict[str, str]:
    return {v: m for v, (m, _) in size_points(profile).items()}


def store_size_lines(sizes: pd.DataFrame) -> list[str]:
    """The curve over store size as a table: models as rows, training episodes as columns."""
    if sizes.empty:
        return []
    cells = sizes.assign(cell=[answers.fmt(r) for _, r in sizes.iterrows()])
    out = cells.pivot_table(index="model", columns="train_episodes", values="cell", aggfunc="first").fillna("—")
    out.columns = [f"{c} episodes" for c in out.columns]
    out.index.name = "model \\ training episodes"
    periods = ", ".join(sorted(set(sizes.periods_ms)))
    seeds = ", ".join(str(n) for n in sorted(set(sizes.n_seeds.astype(int))))
    return ["", f"Success at any step against the store's size (our stepping, pooled over control periods {periods} ms; "
            f"{seeds} training seed(s) per task at every size, the same validation and test episodes; 95 % intervals "
            "over training seeds, then episodes):",
            "", out.to_markdown(), ""]
