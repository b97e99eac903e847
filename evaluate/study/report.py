"""report.md: the paper's three questions (arXiv:2506.08441 §5), each answered in sentences
computed from the tables (:mod:`evaluate.study.answers`), the table and figure each rests on,
and the authors' logged success beside ours where the protocols match."""

from __future__ import annotations

import os
import shutil
import time
from collections import Counter
from pathlib import Path

import pandas as pd

from evaluate.common.outputs import write_provenance, write_table
from evaluate.study import answers, authors, figures, sections, setup, spectrum, tables, verdict
from evaluate.study.cells import FINISHED, STUDY_VERSION, Cell
from evaluate.study.profiles import Profile

QUESTIONS = {
    "q1": "Using the same planner, does the time-aware model perform comparably to the baseline at the default "
          "observation rate, without degrading at lower observation rates?",
    "q2": "For which Δt (control period) does the time-aware model outperform or underperform the baseline?",
    "q3": "Does the time-aware model need more training samples than the baseline?",
}


SUCCESS_CI = ("95 % intervals: training seeds resampled, then each drawn seed's episodes, every task kept; "
              "expert and random have one seed, so only their episodes")
ERROR_CI = ("95 % intervals: training seeds resampled, then each drawn seed's error redrawn from its own interval "
            "over test episodes, every task kept; hold, linear and constant-velocity have none")
WORDS = ("**Words.** *Control period*: the simulated time between two decisions (our Δt); the paper's Δt is a tenth "
         "of it (docs/design.md §1). *Our stepping*: tawm's physics stepping at the control period; *the authors' "
         "stepping*: Meta-World's `env.step` as their code calls it, at paper Δt. A fixed-Δt model away from its own "
         "period runs *direct* (one model step per decision) or *adjusted* (round(period / its Δt) model steps per "
         "decision); tables show the better of the two. References: *hold* repeats the last frame, *linear* and "
         "*constant-velocity* extrapolate it.")
REFS = ("expert", "random")
ERR_REFS = ("hold", "linear", "constant-velocity")


def _missing(line: str | None, cells: list[str], what: str = "") -> str:
    if line is not None:
        return line
    head = f"Not answered by {what}" if what else "Not answered"
    shown = ", ".join(f"`{c}`" for c in cells[:4]) + (f" and {len(cells) - 4} more" if len(cells) > 4 else "")
    return (f"{head}: {len(cells)} computation(s) still missing ({shown})." if cells
            else f"{head}: nothing planned.")


def _metrics(profile: Profile, t: dict[str, pd.DataFrame]) -> dict[str, tuple[dict, pd.DataFrame, bool, str]]:
    """Each measure: its table per baseline (over the tasks and seeds both have), its pooled table,
    whether higher is better, and the missing-cells key."""
    baselines = [v.name for v in profile.variants if v.role == "baseline"]
    out = {"success": ({o: tables.success_under(_against(t, "success", o), "ours") for o in baselines},
                       tables.success_under(t["success"], "ours"),
                       True, "control"),
           "one-step error": ({o: tables.best_mode(_against(t, "one_step_error", o), True) for o in baselines},
                              tables.best_mode(t["one_step_error"], True), False, "prediction")}
    if "error_ahead" in t:
        out[f"error {tables.AHEAD_S:g} s ahead"] = (
            {o: tables.best_mode(_against(t, "error_ahead", o), True) for o in baselines},
            tables.best_mode(t["error_ahead"], True), False, "prediction")
    return out


def render(profile: Profile, t: dict[str, pd.DataFrame], missing: dict[str, list[str]], header: str = "") -> str:
    """The report's markdown from the aggregated tables (pure: the tests feed it synthetic tables)."""
    p, b, ref = profile.primary, profile.reference_baseline, profile.reference_dt_ms
    curve_ms = setup.curve_period_ms(profile)
    m = _metrics(profile, t)
    q1 = {w: answers.q1(vs.get(b, pooled), p, b, ref, hib) for w, (vs, pooled, hib, _) in m.items()}
    curves, sizes = t["learning_curves"], t.get("store_size", pd.DataFrame())
    batch = int(setup.arg(profile.train_args, "--batch-size", 256))
    per_update = f" ({batch} sequences per update)"
    # each measure: its verdict, the missing-cells key, a note on its unit of data
    q3 = {f"one-step error at {ref:g} ms over updates": (answers.q3(curves, p, b, "one_step_error", False),
                                                         "curves", per_update),
          f"success at {curve_ms:g} ms over updates": (answers.q3(curves, p, b, tables.HEADLINE, True), "curves", per_update)}
    size_baseline = next((m for m in sections.size_models(profile).values() if m != p), None)
    if size_baseline is not None:
        q3["success over store size"] = (answers.q3(sizes, p, size_baseline, None, True, "train_episodes", "model"),
                                         "sizes", "")
    q2_line = answers.q2_answer(m, p)
    lines = [f"# Study `{profile.name}`: does a time-aware world model hold up when the control period changes?", "",
             "## At a glance", "", "![success against control period](figures/overview.png)", "",
             "**The rules** (one per question, the same for success and for prediction error):", "",
             f"1. {answers.RULES['q1'].format(ref=ref)}", f"2. {answers.RULES['q2']}", f"3. {answers.RULES['q3']}", "",
             "**The answers** (the time-aware model is " + p + f", the baseline {b}; 95 % intervals):", "",
             f"1. *{QUESTIONS['q1']}* " + _missing(answers.q1_answer(q1, p, b, ref), missing["control"]),
             f"2. *{QUESTIONS['q2']}* " + _missing(q2_line, missing["control"]),
             f"3. *{QUESTIONS['q3']}* " + _missing(answers.q3_answer({w: v for w, (v, *_) in q3.items()}, p),
                                                   missing["curves"]), "",
             "**Setup**:", "", *setup.lines(profile), ""]
    gap = sections.missing_line(missing, t["success"], profile)
    lines += [gap, ""] if gap else []
    redo = sections.recomputed_line(t["cells"])
    lines += [redo, ""] if redo else []
    lines += [WORDS, "", f"## 1. {QUESTIONS['q1']}", ""]
    lines += ["- " + _missing(answers.q1_detail(q1[w], w, p, b, ref), missing[key], w) for w, (*_, key) in m.items()]
    lines += ["", *_coverage(t["success"], p), *_tables_q1(profile, m)]
    lines += [f"## 2. {QUESTIONS['q2']}", ""]
    lines += ["- " + _missing(answers.q2(vs, p, hib, w), missing[key], w) for w, (vs, _, hib, key) in m.items()]
    lines += ["", "All models, both steppings: ![success against control period](figures/success_vs_dt.png)", "",
              "![error against control period](figures/error_vs_dt.png)", ""]
    lines += [f"## 3. {QUESTIONS['q3']}", ""]
    lines += ["- " + _missing(answers.q3_detail(v, w, p, note), missing[key], w) for w, (v, key, note) in q3.items()]
    lines += sections.store_size_lines(sizes)
    lines += ["", sections.checkpoint_note(t, p, curve_ms), "", "![learning curves](figures/learning_curves.png)", "",
              "Every checkpoint's values: [learning_curves.csv](appendix/learning_curves.csv).", ""]
    lines += _paper_section(profile, t["paper"], missing["paper"])
    lines += _protocol_section(profile, t.get("protocol_check"))
    lines += _ablation_section(profile, t)
    lines += spectrum.section(profile, t.get("spectral", pd.DataFrame()), t.get("episodes", pd.DataFrame()))
    lines += _time_consistency(profile, t, missing["time_consistency"])
    lines += _appendix(t, header)
    lines += _cells_section(t["cells"])
    return "\n".join(lines)


def _tables_q1(profile: Profile, m: dict) -> list[str]:
    baselines = [v.name for v in profile.variants if v.role == "baseline"]
    shown = [profile.primary, *baselines]
    (_, success, *_), (_, err, *_) = m["success"], m["one-step error"]
    lines = [f"### Success at any step, our stepping ({SUCCESS_CI})", "",
             sections.wide(success, [*shown, *REFS]), "",
             f"### One-step prediction error on held-out episodes ({ERROR_CI})", "",
             sections.wide(err, [*shown, *ERR_REFS]), "",
             "RMSE over the frame's moving dimensions, each in units of its training-split std; an object's orientation "
             "is scored up to its quaternion's sign. Every model and measure, with counts: "
             "[success.csv](appendix/success.csv), [one_step_error.csv](appendix/one_step_error.csv), "
             f"[error_ahead.csv](appendix/error_ahead.csv) (frame error {tables.AHEAD_S:g} s ahead: at each period "
             f"the horizon nearest it, with its length in `horizon_ms`; none where no horizon lies within "
             f"{tables.AHEAD_TOLERANCE:.0%} of it).", ""]
    return lines


def _paper_section(profile: Profile, paper: pd.DataFrame, missing: list[str]) -> list[str]:
    from evaluate.study.authors import SOURCE

    ours = {m: dict(zip(g.paper_dt_ms, g.ours, strict=True)) for m, g in paper.dropna(subset=["ours"]).groupby("model")}
    theirs = {m: dict(zip(g.paper_dt_ms, g.authors_our_tasks, strict=True))
              for m, g in paper.dropna(subset=["authors_our_tasks"]).groupby("model")}
    line = answers.paper_sentence(ours, theirs, profile.primary, profile.reference_baseline)
    _, tasks = authors.reference(profile.tasks, tuple(paper.paper_dt_ms.unique()) if len(paper) else ())
    return ["## Beside the authors' logs (the authors' stepping)", "",
            f"Their logs ({SOURCE}): success at the last of 100 agent steps, 3 seeds × 10 episodes per task and paper "
            "Δt, Meta-World v2 on MuJoCo 2.1, trained online. *authors, our tasks* is their mean over "
            f"{', '.join(tasks) or 'none of our tasks'} (the row to compare with); *authors, their nine tasks* is the "
            "paper's. *ours*: the same stepping (docs/design.md §7) on Meta-World v3 / MuJoCo 3.3, trained offline, "
            "with the selected checkpoint; *last step* is their metric, *any step* ours. Compare trends across paper "
            "Δt, not single values."
            + (f" Their Euler row is their configuration's, so it stands beside {profile.authors} as well as beside "
               f"{profile.primary}." if profile.authors in set(paper.get("model", ())) else "")
            + (f" Why {profile.authors} differs from their logs is tested one change at a time (recipe, planner, store, "
               f"dynamics) in the `{profile.ablations_in}` profile: its report's section \"The authors' configuration, "
               "one change at a time\"." if profile.ablations_in else ""), "",
            "- " + _missing(line, missing), "", sections.paper_wide(paper), "",
            "With intervals: [paper_comparison.csv](appendix/paper_comparison.csv).", "",
            *_quoted_verdict(profile.ablations_in)]


def _quoted_verdict(name: str) -> list[str]:
    """The verdict of the profile that takes the authors' configuration apart, from its committed answer."""
    found = verdict.published(name) if name else None
    if found is None:
        return []
    text, where = found
    return [f"**Why the authors' configuration scores what it does** (the verdict of the `{name}` profile's committed "
            f"answer, {where}, read from its factors.csv; success at any step, our stepping, better or worse: "
            "intervals apart): " + text, ""]


def _protocol_section(profile: Profile, check: pd.DataFrame | None) -> list[str]:
    if check is None or check.empty:
        return []
    line = sections.protocol_sentence(check, profile)
    return [f"## One control period ({profile.reference_dt_ms:g} ms), two steppings", "",
            *([line, ""] if line else []),
            check.rename(columns={"stepping": f"stepping, control period {profile.reference_dt_ms:g} ms"})
            .round(3).to_markdown(index=False), ""]


def _ablation_section(profile: Profile, t: dict[str, pd.DataFrame]) -> list[str]:
    table = sections.ablation_table(profile, t["success"], t["one_step_error"],
                                    t.get("one_step_error_offset_removed", pd.DataFrame()))
    if table.empty:
        return []
    found = verdict.paragraph(t.get("factors", pd.DataFrame()))
    return ["## The authors' configuration, one change at a time", "",
            "**Verdict** (success at any step, our stepping, each pair over the tasks and seeds both ran; better or "
            "worse: intervals apart): " + (found or "not yet: no pair of variants differing in one factor has run."),
            "", "Success at any step under our stepping and the one-step prediction error; 95 % intervals as above (these "
            "variants train on fewer seeds; with one, only its episodes are resampled). — : not run yet.", "",
            table.to_markdown(index=False), "",
            "Every pair at every period, with both values: [factors.csv](appendix/factors.csv).", ""]


def _time_consistency(profile: Profile, t: dict[str, pd.DataFrame], missing: list[str]) -> list[str]:
    if not profile.time_consistency:
        return []
    lines = [f"## Time-consistency options ({profile.primary} discounts per second and learns the reward at the "
             "window's end)", ""]
    for variant in profile.time_consistency:
        sub_s, sub_e, _ = _versus(t, variant)
        found = [x for x in (answers.q2({profile.primary: sub_s}, variant, True, "success"),
                             answers.q2({profile.primary: sub_e}, variant, False, "one-step error")) if x]
        lines += [f"- {x}" for x in found] or [f"- {variant}: " + _missing(None, [n for n in missing if f"/{variant}/" in n])]
    return lines + [""]


def _appendix(t: dict[str, pd.DataFrame], header: str) -> list[str]:
    sel = t.get("selection", pd.DataFrame())
    return ["## Appendix", "", "### Controller checkpoints", "",
            "Each run's closed loop (both steppings) plans with the checkpoint whose policy prior succeeded most often "
            "on the validation seed (`python -m evaluate.closed_loop.select`; it runs the simulator, on seeds the "
            "closed-loop tables do not use): [checkpoints.csv](appendix/checkpoints.csv) "
            f"({int(sel.chosen.sum()) if len(sel) else 0} runs), every checkpoint scored: "
            "[selection.csv](appendix/selection.csv).", "", "### Provenance", "", header, ""]


def _versus(t: dict[str, pd.DataFrame], other: str) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None]:
    """Success (protocol ours), one-step error and the error a quarter second ahead, each at its
    better mode, of the primary and ``other`` over the strata both have: what a comparison
    sentence is computed from."""
    ahead = tables.best_mode(_against(t, "error_ahead", other), lower_is_better=True) if "error_ahead" in t else None
    return (tables.success_under(_against(t, "success", other), "ours"),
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
            "models ran; what is missing is listed at the end.", ""]



def _cells_section(cells: pd.DataFrame) -> list[str]:
    counts = cells.status.value_counts().to_dict() if len(cells) else {}
    lines = ["### Computations (cells)", "",
             "A *cell* is one command the study runs (a store, a training run, a prediction-error or closed-loop "
             "evaluation, a checkpoint selection): " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
             + "; every one with its arguments: [cells.csv](appendix/cells.csv).", ""]
    bad = cells[cells.status.isin(["failed", "skipped", "unavailable"])] if len(cells) else cells
    if len(bad):
        lines += [bad[["cell", "status", "error"]].to_markdown(index=False), ""]
    idle = cells[cells.status == "not run"] if len(cells) else cells
    if len(idle):  # a study stopped part-way (--stop-after): every cell it did not run, by name
        lines += [f"<details><summary>{len(idle)} cells not run (the invocation stopped before them; rerunning "
                  "continues)</summary>", "", *[f"- `{n}`" for n in idle.cell], "", "</details>", ""]
    return lines



def missing_cells(cells: list[Cell], status: dict[str, dict], profile: Profile) -> dict[str, list[str]]:
    def names(pred) -> list[str]:
        return [c.name for c in cells if pred(c) and status[c.name]["status"] not in FINISHED]

    core = {profile.primary, profile.reference_baseline} | {v.name for v in profile.variants if v.role == "baseline"}
    sized = sections.size_models(profile)
    final = lambda c: c.facts.get("final", True)  # noqa: E731
    return {
        "control": names(lambda c: c.stage == "closed_loop" and c.facts.get("protocol") == "ours" and final(c)
                         and c.facts.get("variant") in core),
        "prediction": names(lambda c: c.stage == "prediction_error" and final(c) and c.facts.get("variant") in core),
        "curves": names(lambda c: not final(c) and c.facts.get("variant") in core),
        "paper": names(lambda c: c.stage == "closed_loop" and c.facts.get("protocol") == "tawm-paper"
                       and c.facts.get("variant") in core | {profile.rk4}),
        "time_consistency": names(lambda c: c.facts.get("variant") in profile.time_consistency),
        "sizes": names(lambda c: c.stage == "closed_loop" and c.facts.get("protocol") == "ours" and final(c)
                       and c.facts.get("variant") in sized),
    }


def build_tables(cells: list[Cell], status: dict[str, dict], profile: Profile) -> dict[str, pd.DataFrame]:
    pe, episodes = tables.prediction_rows(cells, status), tables.episode_rows(cells, status)
    success, err = tables.success(episodes), tables.one_step_error(pe)  # success at any step (tables.HEADLINE)
    ahead, by_ahead = tables.error_ahead(pe), [*tables.KEY, "horizon_ms"]
    others = [v.name for v in profile.variants if v.name != profile.primary]
    return {"cells": tables.cell_table(cells, status), "prediction_error": pe, "episodes": episodes,
            "validation": tables.validation_rows(cells, status), "selection": tables.selection_rows(cells, status),
            "one_step_error": tables.over_seeds(err), "success": success,
            "one_step_error_offset_removed": tables.over_seeds(tables.one_step_error(pe, metric="frame_rmse_offset_removed")),
            "error_ahead": tables.over_seeds(ahead, by_ahead),
            "error_ahead_paired": tables.paired_error(ahead, profile.primary, others, by_ahead),
            "one_step_error_paired": tables.paired_error(err, profile.primary, others),
            "success_paired": tables.paired_success(episodes, profile.primary, others),
            "learning_curves": tables.learning_curves(pe, episodes, profile.reference_dt_ms,
                                                      setup.curve_period_ms(profile)),
            "paper": authors.paper_table(tables.success(episodes, "success_final"), profile, success),
            "protocol_check": sections.protocol_check(episodes, profile),
            "spectral": spectrum.spectral_rows(cells, status),
            "store_size": tables.store_size(episodes, sections.size_points(profile)),
            "factors": verdict.factor_rows(profile, episodes)}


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
    figures.learning_curves(t["learning_curves"], out / "figures" / "learning_curves.png",
                            profile.reference_dt_ms, setup.curve_period_ms(profile))
    figures.overview(tables.best_mode(t["success"], False, ("protocol",)), t["paper"], profile,
                     out / "figures" / "overview.png")
    (out / "appendix").mkdir(exist_ok=True)
    for name, df in sections.appendix_tables(t).items():
        df.to_csv(out / "appendix" / f"{name}.csv", index=False, float_format="%.6g")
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
    """Copy report.md to ``target``/results.md, its figures and linked CSVs to ``target``/results/
    (links rewritten), e.g. ``--publish docs`` for the committed answer; the full tables stay in
    the results folder."""
    images = target / "results"
    images.mkdir(parents=True, exist_ok=True)
    for f in [*(out / "figures").glob("*.png"), *(out / "appendix").glob("*.csv")]:
        shutil.copy2(f, images / f.name)
    text = (out / "report.md").read_text().replace("](figures/", "](results/").replace("](appendix/", "](results/")
    note = f"Generated by `python -m evaluate.study` into `{out}`; its tables are there, not here.\n\n"
    path = target / "results.md"
    path.write_text(text.replace("\n\n", "\n\n" + note, 1))
    return path
