"""report.md: the paper's three questions (arXiv:2506.08441 §5), each answered in sentences
computed from the tables (:mod:`evaluate.study.answers`), the table and figure each rests on,
and the authors' logged success beside ours where the protocols match."""

from __future__ import annotations

import itertools
import os
import shutil
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from evaluate.common.outputs import write_provenance, write_table
from evaluate.study import answers, figures, tables
from evaluate.study.cells import FINISHED, STUDY_VERSION, Cell
from evaluate.study.profiles import Profile

QUESTIONS = {
    "q1": "Using the same planner, does the time-aware model perform comparably to the baseline at the default "
          "observation rate, without degrading at lower observation rates?",
    "q2": "For which Δt does the time-aware model outperform or underperform the baseline?",
    "q3": "Does the time-aware model need more training samples than the baseline?",
}


def _ours(success: pd.DataFrame, protocol: str) -> pd.DataFrame:
    sel = success[success.protocol == protocol] if len(success) else success
    return tables.best_mode(sel, lower_is_better=False)


def paper_table(final: pd.DataFrame, profile: Profile, any_step: pd.DataFrame | None = None) -> pd.DataFrame:
    """Our tawm-paper success at the last step (their metric; ``final``) beside the authors' logs
    (evaluate.closed_loop.report.PAPER_REFERENCE), and ours at any step (``any_step``) beside it."""
    from evaluate.closed_loop.report import PAPER_REFERENCE

    present = {v.name for v in profile.variants}
    names = {"baseline": (profile.reference_baseline,), "RK4": (profile.rk4,),
             "Euler": (profile.primary, *([profile.authors] if profile.authors in present else []))}
    ours, anyw = _ours(final, "tawm-paper"), _ours(any_step if any_step is not None else final.iloc[:0], "tawm-paper")

    def cell(table: pd.DataFrame, variant: str, dt: float):
        mine = table[(table.variant == variant) & np.isclose(table.dt_ms.astype(float), dt)] if len(table) else table
        return mine.iloc[0] if len(mine) else None

    rows = []
    for label, ref in PAPER_REFERENCE.items():
        for variant, (dt, theirs) in itertools.product(next(v for k, v in names.items() if k in label), ref.items()):
            r, a = cell(ours, variant, dt), cell(anyw, variant, dt)
            rows.append({"model": variant, "paper_dt_ms": dt, "authors": theirs,
                         "ours": np.nan if r is None else r.value, "ci_low": np.nan if r is None else r.ci_low,
                         "ci_high": np.nan if r is None else r.ci_high, "n": 0 if r is None else int(r.n),
                         "ours_any_step": np.nan if a is None else a.value})
    return pd.DataFrame(rows)


def _missing(line: str | None, cells: list[str]) -> str:
    if line is not None:
        return line
    shown = ", ".join(cells[:8]) + (f" and {len(cells) - 8} more" if len(cells) > 8 else "")
    return f"Not answered: cells {shown or '(none planned)'} missing."


def _md(df: pd.DataFrame, cols: list[str]) -> str:
    if df is None or df.empty:
        return "(no rows)"
    return df[cols].round(4).to_markdown(index=False)


def render(profile: Profile, t: dict[str, pd.DataFrame], missing: dict[str, list[str]], header: str = "") -> str:
    """The report's markdown from the aggregated tables (pure: the tests feed it synthetic tables)."""
    err = tables.best_mode(t["one_step_error"], lower_is_better=True)
    ours = _ours(t["success"], "ours")
    baselines = [v.name for v in profile.variants if v.role == "baseline"]
    p, b, ref = profile.primary, profile.reference_baseline, profile.reference_dt_ms
    pairs = {o: _versus(t, o) for o in baselines}
    s_vs, e_vs, a_vs = ({o: v[i] for o, v in pairs.items()} for i in range(3))
    ahead = tables.best_mode(t["error_ahead"], lower_is_better=True) if "error_ahead" in t else None
    ahead_what = f"frame error {tables.AHEAD_S:g} s ahead"
    batch = int(profile.train_args[profile.train_args.index("--batch-size") + 1]) if "--batch-size" in profile.train_args else 256
    cols = ["variant", "mode", "dt_ms", "value", "ci_low", "ci_high", "n_seeds", "n_tasks"]
    lines = [f"# Study `{profile.name}`: the paper's three questions", "", header, "",
             f"## 1. {QUESTIONS['q1']}", "",
             "- " + _missing(answers.q1(s_vs.get(b, ours), p, b, ref, True, "success at any step"), missing["control"]),
             "- " + _missing(answers.q1(e_vs.get(b, err), p, b, ref, False, "one-step prediction error"), missing["prediction"]),
             *(["- " + _missing(answers.q1(a_vs.get(b, ahead), p, b, ref, False, ahead_what), missing["prediction"])]
               if ahead is not None else []), "",
             "Rests on `tables/success.csv` (protocol ours; figure `figures/success_vs_dt.png`) and "
             "`tables/one_step_error.csv` (figure `figures/error_vs_dt.png`).", "",
             "![success against Δt](figures/success_vs_dt.png)", "", "![error against Δt](figures/error_vs_dt.png)", "",
             *_coverage(ours, p), f"## 2. {QUESTIONS['q2']}", "",
             "- " + _missing(answers.q2(s_vs, p, True, "success at any step"), missing["control"]),
             "- " + _missing(answers.q2(e_vs, p, False, "one-step prediction error"), missing["prediction"]),
             *(["- " + _missing(answers.q2(a_vs, p, False, ahead_what), missing["prediction"])] if ahead is not None else []),
             "",
             "### Success at any step, protocol ours (95 % CI over seeds and episodes)", "", _md(ours, [*cols, "n"]), "",
             "### One-step held-out prediction error (95 % CI over seeds; one seed of one task: over its test episodes; one seed over several tasks: none)", "",
             _md(err, cols), "",
             "RMSE over the frame's moving dimensions, each in units of its training-split std, on the "
             "trainer's test episodes (the references on the same ones); an object's orientation is scored "
             "up to its quaternion's sign (q and -q are one rotation; lever-pull's frame flips its lever's).", "",
             *([f"### Held-out frame error {tables.AHEAD_S:g} s ahead (the horizon closest to it at each Δt, `horizon_ms`; "
                "95 % CI as above)", "", _md(ahead, [*cols[:3], "horizon_ms", *cols[3:]]), "",
                "One step ahead, the references (hold, constant velocity) are near-exact at short Δt and every "
                "latent model carries its readout's error; a quarter second ahead the frames have moved, which is "
                "where a model's dynamics show (`tables/error_ahead.csv`).", ""] if ahead is not None else []),
             f"## 3. {QUESTIONS['q3']}", "",
             "- " + _missing(answers.q3(t["learning_curves"], p, b, "one_step_error", batch, False,
                                        f"held-out one-step error at {ref:g} ms"), missing["curves"]),
             "- " + _missing(answers.q3(t["learning_curves"], p, b, tables.HEADLINE, batch, True,
                                        f"success at any step at {ref:g} ms"), missing["curves"]), "",
             "Rests on `tables/learning_curves.csv` (figure `figures/learning_curves.png`; held-out losses per "
             "update in `tables/validation.csv`).", "", "![learning curves](figures/learning_curves.png)", "", _md(t["learning_curves"], ["variant", "metric", "update", "value",
                                                                                    "ci_low", "ci_high", "n_seeds"]), ""]
    lines += _paper_section(profile, t["paper"], missing["paper"])
    lines += _time_consistency(profile, t, missing["time_consistency"])
    lines += _selection_section(t.get("selection", pd.DataFrame()))
    lines += _cells_section(t["cells"])
    return "\n".join(lines)


def _versus(t: dict[str, pd.DataFrame], other: str) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None]:
    """Success (protocol ours), one-step error and the error a quarter second ahead, each at its
    better mode, of the primary and ``other`` over the strata both have: what a comparison
    sentence is computed from."""
    ahead = tables.best_mode(_against(t, "error_ahead", other), lower_is_better=True) if "error_ahead" in t else None
    return (_ours(_against(t, "success", other), "ours"),
            tables.best_mode(_against(t, "one_step_error", other), lower_is_better=True), ahead)


def _against(t: dict[str, pd.DataFrame], key: str, other: str) -> pd.DataFrame:
    """The ``key`` table for comparing the primary with ``other``: over the strata both have
    (``key``_paired, tables.paired) where the study built it, else the pooled table."""
    pt = t.get(f"{key}_paired")
    if pt is None:
        return t[key]
    return pt[pt.against == other].drop(columns="against") if len(pt) else pt.drop(columns="against")


def _coverage(success: pd.DataFrame, primary: str) -> list[str]:
    """A study stopped part-way can compare rows over different task sets: say which."""
    if success.empty or primary not in set(success.variant):
        return []
    full = int(success[success.variant == primary].n_tasks.max())
    short = success[(success.n_tasks < full) & (success.role != "reference")].groupby("variant").n_tasks.max()
    if short.empty:
        return []
    parts = ", ".join(f"{v} {int(n)}" for v, n in short.items())
    return [f"Partial rows: {primary}'s success covers {full} task(s), these fewer ({parts}). The tables below pool "
            "each row over its own tasks; every comparison sentence uses only the tasks and seeds both "
            "models ran (`tables/success_paired.csv`, `tables/one_step_error_paired.csv`; the missing cells are "
            "listed under Cells).", ""]


def _paper_section(profile: Profile, paper: pd.DataFrame, missing: list[str]) -> list[str]:
    ours = {m: dict(zip(g.paper_dt_ms, g.ours, strict=True)) for m, g in paper.dropna(subset=["ours"]).groupby("model")}
    theirs = {m: dict(zip(g.paper_dt_ms, g.authors, strict=True)) for m, g in paper.groupby("model")}
    line = answers.paper_sentence(ours, theirs, profile.primary, profile.reference_baseline)
    value_vars = ["authors", "ours", *(["ours_any_step"] if "ours_any_step" in paper else [])]
    long = paper.melt(id_vars=["model", "paper_dt_ms"], value_vars=value_vars, var_name="source")
    wide = long.pivot_table(index=["model", "source"], columns="paper_dt_ms", values="value", aggfunc="first",
                            dropna=False).round(3)
    wide.columns = [f"{c:g} ms" for c in wide.columns]
    return ["## Beside the authors' logs (protocol `tawm-paper`)", "",
            "Their numbers: mean success at the last of 100 agent steps over their 9 tasks, 10 episodes × 3 seeds "
            "per task and Δt, unseeded random layouts, Meta-World v2 on MuJoCo 2.1, trained online. Ours: the "
            "same stepping (docs/design.md §7) on Meta-World v3 / MuJoCo 3.3, trained offline, on this profile's "
            f"{len(profile.tasks)} task(s) — so compare trends and rankings across Δt, not single cells. `ours` is "
            "their metric (success at the last step); `ours_any_step` is the study's (the scripted expert's "
            "last-step success is near 0 on lever-pull here: `closed_loop/tawm-paper/*/references`)."
            + (f" Their Euler row is their configuration's, so it stands beside {profile.authors} (`--config "
               "authors`, trained on the long-hold store) as well as beside our primary."
               if profile.authors in set(paper.get("model", ())) else ""), "",
            "- " + _missing(line, missing), "", wide.to_markdown() if len(wide) else "(no rows)", "",
            "Per-cell intervals: `tables/paper_comparison.csv`.", ""]


def _time_consistency(profile: Profile, t: dict[str, pd.DataFrame], missing: list[str]) -> list[str]:
    lines = ["## Time-consistency options (the primary discounts per second and trains on the window's end reward)", ""]
    for variant in profile.time_consistency:
        sub_s, sub_e, sub_a = _versus(t, variant)
        s = answers.q2({profile.primary: sub_s}, variant, True, "success")
        e = answers.q2({profile.primary: sub_e}, variant, False, "one-step prediction error")
        a = answers.q2({profile.primary: sub_a}, variant, False, f"frame error {tables.AHEAD_S:g} s ahead") \
            if sub_a is not None else None
        names = [m for m in missing if f"/{variant}/" in m]
        found = [line for line in (s, e, a) if line is not None]
        lines += [f"- {line}" for line in found] or [f"- {variant}: {_missing(None, names)}"]
    return lines + [""]


def _cells_section(cells: pd.DataFrame) -> list[str]:
    counts = cells.status.value_counts().to_dict() if len(cells) else {}
    lines = ["## Cells", "", ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + ".", ""]
    bad = cells[cells.status.isin(["failed", "skipped", "unavailable"])] if len(cells) else cells
    if len(bad):
        lines += [bad[["cell", "status", "error"]].to_markdown(index=False), ""]
    idle = cells[cells.status == "not run"] if len(cells) else cells
    if len(idle):  # a study stopped part-way (--stop-after): every cell it did not run, by name
        lines += [f"<details><summary>{len(idle)} cells not run (the invocation stopped before them; rerunning "
                  "continues)</summary>", "", *[f"- `{n}`" for n in idle.cell], "", "</details>", ""]
    return lines


def _selection_section(selection: pd.DataFrame) -> list[str]:
    if selection.empty:
        return []
    chosen = selection[selection.chosen]
    return ["## Controller checkpoints", "",
            "Each run's closed loop (protocol ours and tawm-paper) plans with the checkpoint whose policy prior "
            "succeeded most often on the validation seeds (`python -m evaluate.closed_loop.select`; online "
            "selection: it runs the simulator, on seeds the closed-loop tables do not use). The learning curves "
            "score every checkpoint instead. Every checkpoint's validation success: `tables/selection.csv`.", "",
            chosen[["variant", "task", "seed", "update", "success", "ci_low", "ci_high", "episodes"]]
            .round(3).to_markdown(index=False), ""]


def missing_cells(cells: list[Cell], status: dict[str, dict], profile: Profile) -> dict[str, list[str]]:
    def names(pred) -> list[str]:
        return [c.name for c in cells if pred(c) and status[c.name]["status"] not in FINISHED]

    core = {profile.primary, profile.reference_baseline} | {v.name for v in profile.variants if v.role == "baseline"}
    final = lambda c: c.facts.get("final", True)  # noqa: E731
    return {
        "control": names(lambda c: c.stage == "closed_loop" and c.facts.get("protocol") == "ours" and final(c)
                         and c.facts.get("variant") in core),
        "prediction": names(lambda c: c.stage == "prediction_error" and final(c) and c.facts.get("variant") in core),
        "curves": names(lambda c: not final(c) and c.facts.get("variant") in core),
        "paper": names(lambda c: c.stage == "closed_loop" and c.facts.get("protocol") == "tawm-paper"
                       and c.facts.get("variant") in core | {profile.rk4}),
        "time_consistency": names(lambda c: c.facts.get("variant") in profile.time_consistency),
    }


def build_tables(cells: list[Cell], status: dict[str, dict], profile: Profile) -> dict[str, pd.DataFrame]:
    pe, episodes = tables.prediction_rows(cells, status), tables.episode_rows(cells, status)
    success, err = tables.success(episodes), tables.one_step_error(pe)  # success at any step (tables.HEADLINE)
    ahead, by_ahead = tables.error_ahead(pe), [*tables.KEY, "horizon_ms"]
    others = [v.name for v in profile.variants if v.name != profile.primary]
    return {"cells": tables.cell_table(cells, status), "prediction_error": pe, "episodes": episodes,
            "validation": tables.validation_rows(cells, status), "selection": tables.selection_rows(cells, status),
            "one_step_error": tables.over_seeds(err), "success": success,
            "error_ahead": tables.over_seeds(ahead, by_ahead),
            "error_ahead_paired": tables.paired_error(ahead, profile.primary, others, by_ahead),
            "one_step_error_paired": tables.paired_error(err, profile.primary, others),
            "success_paired": tables.paired_success(episodes, profile.primary, others),
            "learning_curves": tables.learning_curves(pe, episodes, profile.reference_dt_ms),
            "paper": paper_table(tables.success(episodes, "success_final"), profile, success)}


def write_report(out: Path, profile: Profile, cells: list[Cell], status: dict[str, dict], cfg, wall_s: float) -> dict:
    from tawm_data.common import provenance

    t = build_tables(cells, status, profile)
    (out / "tables").mkdir(exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    for name, df in t.items():
        stem = "paper_comparison" if name == "paper" else name
        if len(df.columns):
            write_table(df.astype({c: str for c in df.columns if df[c].dtype == object}), out / "tables" / stem)
    figures.error_vs_dt(tables.best_mode(t["one_step_error"], True), out / "figures" / "error_vs_dt.png")
    figures.success_vs_dt(tables.best_mode(t["success"], False, ("protocol",)), t["paper"],
                          out / "figures" / "success_vs_dt.png")
    figures.learning_curves(t["learning_curves"], out / "figures" / "learning_curves.png")
    import platform

    import torch

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    finished = [s for s in status.values() if s["status"] in FINISHED]
    ran = sum(s.get("wall_s", 0) or 0 for s in finished)
    header = (f"Profile: {profile.description}. {len(profile.tasks)} task(s), seeds {list(profile.seeds)}. "
              f"Commit {provenance.git_commit()}; written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
              f"by an invocation of {wall_s:.0f} s with {cfg.workers} worker(s) × {cfg.threads} thread(s). "
              f"All finished cells: {ran:.0f} s of cell time{_span(finished)}{_arrangements(finished)}. Machine: "
              f"{platform.platform()}, {os.cpu_count()} CPU cores, {gpu}.")
    report = out / "report.md"
    report.write_text(render(profile, t, missing_cells(cells, status, profile), header))
    write_provenance(out / "provenance.json", cfg, study_version=STUDY_VERSION, profile=profile,
                     cells={c.name: {"digest": c.digest, "status": status[c.name]["status"]} for c in cells})
    return {"report": report, "tables": out / "tables", "figures": out / "figures"}


def _arrangements(finished: list[dict]) -> str:
    """How the finished cells ran, from their markers (older markers do not say)."""
    counts = Counter((s["workers"], s["threads"]) if "workers" in s else None for s in finished)
    parts = [f"{n} with {w} worker(s) × {t} thread(s)" for (w, t), n in
             sorted(((k, n) for k, n in counts.items() if k is not None), key=lambda kn: -kn[1])]
    if counts.get(None):
        parts.append(f"{counts[None]} not recording their workers")
    return f"; cells run {', '.join(parts)}" if parts else ""


def _span(finished: list[dict]) -> str:
    """When the finished cells ran (over every invocation), from their markers' finish times."""
    import datetime as dt

    ends = [(dt.datetime.strptime(s["finished"], "%Y-%m-%dT%H:%M:%SZ"), s.get("wall_s") or 0.0)
            for s in finished if s.get("finished")]
    if not ends:
        return ""
    first = min(end - dt.timedelta(seconds=wall) for end, wall in ends)
    last = max(end for end, _ in ends)
    return f", between {first:%Y-%m-%d %H:%M} and {last:%Y-%m-%d %H:%M} UTC ({(last - first).total_seconds() / 3600:.2f} h wall)"


def publish(out: Path, target: Path) -> Path:
    """Copy report.md to ``target``/results.md and its figures to ``target``/results/ (links rewritten),
    e.g. ``--publish docs`` for the committed answer; the tables stay in the results folder."""
    images = target / "results"
    images.mkdir(parents=True, exist_ok=True)
    for fig in (out / "figures").glob("*.png"):
        shutil.copy2(fig, images / fig.name)
    text = (out / "report.md").read_text().replace("](figures/", "](results/")
    note = f"Generated by `python -m evaluate.study` into `{out}`; its tables are there, not here.\n\n"
    path = target / "results.md"
    path.write_text(text.replace("\n\n", "\n\n" + note, 1))
    return path
