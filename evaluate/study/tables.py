"""The study's tidy tables, gathered from its finished cells' own outputs and aggregated.

Intervals (95 %), for success and prediction error alike: the hierarchical bootstrap of
:mod:`evaluate.study.bootstrap` (tasks kept as strata; training seeds resampled, then each drawn
seed's evaluation episodes). With one seed and one task an error's interval is that cell's own
bootstrap over test episodes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from evaluate.study import bootstrap
from evaluate.study.cells import FINISHED, Cell

KEY = ["variant", "role", "mode", "dt_ms"]
AGG = [*KEY, "value", "ci_low", "ci_high", "n_seeds", "n_tasks"]


def cell_table(cells: list[Cell], status: dict[str, dict]) -> pd.DataFrame:
    rows = [{"cell": c.name, "stage": c.stage, "status": status[c.name]["status"],
             "wall_s": status[c.name].get("wall_s", np.nan), "error": status[c.name].get("error", ""),
             "digest": c.digest, "argv": " ".join(c.argv), "reproduced": status[c.name].get("reproduced")}
            for c in cells]
    return pd.DataFrame(rows)


def _finished(cells: list[Cell], status: dict[str, dict], stage: str) -> list[Cell]:
    return [c for c in cells if c.stage == stage and status[c.name]["status"] in FINISHED]


def _gather(cells: list[Cell], status: dict[str, dict], stage: str, file: str, reference_name: str,
            rename: dict[str, str] | None = None) -> pd.DataFrame:
    """One table of every finished ``stage`` cell's ``file``, each row tagged with its cell's
    variant, role, training seed and checkpoint update (references: named by ``reference_name``)."""
    frames = []
    for c in _finished(cells, status, stage):
        path = Path(c.out) / file
        if not path.exists():
            continue
        df = pd.read_parquet(path).rename(columns=rename or {})
        if c.facts.get("role") == "reference":
            df = df.assign(variant=df[reference_name], role="reference", seed=0, update=np.nan, final=True)
        else:
            df = df.assign(variant=c.facts["variant"], role=c.facts["role"], seed=c.facts["seed"],
                           update=c.facts["update"], final=c.facts["final"])
        frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def prediction_rows(cells: list[Cell], status: dict[str, dict]) -> pd.DataFrame:
    """Every finished prediction-error cell's table (references named by their model column)."""
    return _gather(cells, status, "prediction_error", "prediction_error.parquet", "model")


def episode_rows(cells: list[Cell], status: dict[str, dict]) -> pd.DataFrame:
    """Every finished closed-loop cell's episodes; ``seed`` is the training seed, ``eval_seed`` the episodes'."""
    return _gather(cells, status, "closed_loop", "episodes.parquet", "kind", {"seed": "eval_seed"})


def _csv_rows(cells: list[Cell], status: dict[str, dict], stage: str, file: str, select=None) -> pd.DataFrame:
    """Every finished ``stage`` cell's ``file`` (csv in its output folder), tagged with its cell's
    variant, role, task and training seed; ``select`` filters or extends each table first."""
    frames = []
    for c in _finished(cells, status, stage):
        path = Path(c.out) / file
        if path.exists():
            df = pd.read_csv(path)
            df = select(df) if select else df
            frames.append(df.assign(variant=c.facts["variant"], role=c.facts["role"], task=c.facts["task"],
                                    seed=c.facts["seed"]))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def validation_rows(cells: list[Cell], status: dict[str, dict]) -> pd.DataFrame:
    """Held-out (validation) losses against updates, from each finished run's metrics.csv."""
    return _csv_rows(cells, status, "train", "metrics.csv", lambda df: df[df.split == "val"])


def selection_rows(cells: list[Cell], status: dict[str, dict]) -> pd.DataFrame:
    """Every finished select cell's validation success per checkpoint; ``chosen`` marks the one
    its closed loop plans with (selection.csv lists it first)."""
    rows = _csv_rows(cells, status, "select", "selection.csv", lambda df: df.assign(chosen=np.arange(len(df)) == 0))
    return rows if len(rows) else pd.DataFrame(columns=["chosen"])


# -- aggregation ---------------------------------------------------------------------------------
def one_step_error(pe: pd.DataFrame, final: bool = True, metric: str = "frame_rmse") -> pd.DataFrame:
    """One-step (H = 1) frame RMSE over all groups, per cell: variant, mode, task, seed, dt, update
    (``metric`` frame_rmse_offset_removed: each dimension's mean error removed first)."""
    if pe.empty:
        return pd.DataFrame(columns=[*KEY, "task", "seed", "update", "value", "ci_low", "ci_high"])
    sel = pe[(pe.metric == metric) & (pe.group == "overall") & (pe.horizon == 1)]
    if final:
        sel = sel[sel.final.astype(bool)]
    sel = sel.assign(mode=sel["mode"].fillna("").replace("", "own"))
    return sel[[*KEY, "task", "seed", "update", "value", "ci_low", "ci_high"]].reset_index(drop=True)


AHEAD_S = 0.25
"""The physical horizon of the report's second prediction measure (the offline recipe's frame-error target)."""
AHEAD_TOLERANCE = 0.25
"""A period is read at the horizon nearest AHEAD_S only within this fraction of it (500 ms: one step is not 0.25 s)."""


def error_ahead(pe: pd.DataFrame, seconds: float = AHEAD_S, final: bool = True) -> pd.DataFrame:
    """Frame RMSE over all groups ``seconds`` of simulated time ahead, per cell (the columns of
    :func:`one_step_error`): at each Δt the horizon closest to it among those every row of that Δt
    was scored at, so all models of a Δt are read at the same horizon (20 ms: 12 steps, 240 ms); a
    Δt with no such horizon within AHEAD_TOLERANCE of ``seconds`` (500 ms for 0.25 s) has no row."""
    columns = [*KEY, "task", "seed", "update", "value", "ci_low", "ci_high", "horizon_ms"]
    if pe.empty:
        return pd.DataFrame(columns=columns)
    sel = pe[(pe.metric == "frame_rmse") & (pe.group == "overall") & (pe.horizon >= 1)]
    if final:
        sel = sel[sel.final.astype(bool)]
    keep = []
    for _, rows in sel.groupby("dt_ms"):
        by_model = rows.groupby(["variant", "mode", "task", "seed"], dropna=False)
        shared = set.intersection(*(set(g.horizon_ms) for _, g in by_model))
        best = min(shared, key=lambda h: (abs(h - 1000 * seconds), h)) if shared else None
        if best is not None and abs(best - 1000 * seconds) <= AHEAD_TOLERANCE * 1000 * seconds:
            keep.append(rows[rows.horizon_ms == best])
    sel = pd.concat(keep) if keep else sel.iloc[:0]
    sel = sel.assign(mode=sel["mode"].fillna("").replace("", "own"))
    return sel[columns].reset_index(drop=True)


def complete_seeds(g: pd.DataFrame) -> pd.DataFrame:
    """The rows of the training seeds that cover every task of ``g`` (all rows when none does).

    A partial study's seed on one task would otherwise stand beside seeds over three: in a mean
    over seeds its spread is not seed noise, and in a mean over strata its task counts twice."""
    tasks = set(g.task)
    complete = [s for s, t in g.groupby("seed").task if set(t) == tasks]
    return g[g.seed.isin(complete)] if complete else g


def over_seeds(df: pd.DataFrame, by: list[str] = KEY) -> pd.DataFrame:
    """Mean over tasks of the mean over seeds, with the hierarchical interval (module docstring),
    over the :func:`complete_seeds` of each group."""
    rows = []
    for key, g in df.groupby(by, dropna=False, sort=True):
        g = complete_seeds(g)
        per_seed = g.groupby("seed").value.mean()
        value, lo, hi = bootstrap.error_ci(g)
        if len(per_seed) == 1 and len(g) == 1:  # one cell: its own interval over test episodes
            lo, hi = float(g.ci_low.iloc[0]), float(g.ci_high.iloc[0])
        rows.append({**dict(zip(by, key, strict=True)), "value": value, "ci_low": lo, "ci_high": hi,
                     "n_seeds": len(per_seed), "n_tasks": g.task.nunique()})
    return pd.DataFrame(rows, columns=[*by, "value", "ci_low", "ci_high", "n_seeds", "n_tasks"])


HEADLINE = "success_any"
"""The study's success: at any step of the episode (the closed loop's headline). The authors'
metric, success at the last step, is near 0 for the scripted expert on lever-pull in Meta-World v3
(success holds during the episode, not at its end), so it is used only beside their logs
(authors.paper_table)."""


def success(episodes: pd.DataFrame, metric: str = HEADLINE, final: bool = True,
            by: tuple[str, ...] = ("protocol",)) -> pd.DataFrame:
    """Mean ``metric`` of each (variant, mode, Δt, ...): over tasks of the mean over training seeds
    of each seed's episodes (all its evaluation seeds), with the hierarchical interval, over the
    :func:`complete_seeds` of each group (so every task weighs the same)."""
    cols = [*KEY, *by, "value", "ci_low", "ci_high", "n_seeds", "n_tasks", "n"]
    if episodes.empty:
        return pd.DataFrame(columns=cols)
    ep = episodes[episodes.final.astype(bool)] if final else episodes
    ep = ep.assign(mode=ep["mode"].fillna("").replace("", "own"))
    ep = ep.assign(dt_ms=ep.paper_dt_ms.where(ep.protocol == "tawm-paper", ep.dt_ms))
    rows = []
    for key, g in ep.groupby([*KEY, *by], dropna=False, sort=True):
        g = complete_seeds(g)
        value, lo, hi = bootstrap.success_ci(g, metric)
        rows.append({**dict(zip([*KEY, *by], key, strict=True)), "value": value, "ci_low": lo, "ci_high": hi,
                     "n_seeds": g.seed.nunique(), "n_tasks": g.task.nunique(), "n": len(g)})
    return pd.DataFrame(rows, columns=cols)


def _common_strata(rows: pd.DataFrame, strata: list[str]) -> pd.DataFrame:
    """The rows in the strata every variant of ``rows`` has (see :func:`shared_strata`)."""
    if rows.empty:
        return rows
    count = rows.groupby(strata, dropna=False).variant.nunique()
    every = count[count == rows.variant.nunique()].index
    return rows[pd.MultiIndex.from_frame(rows[strata]).isin(every)]


def shared_strata(rows: pd.DataFrame, a: str, b: str, strata: list[str]) -> pd.DataFrame:
    """The rows of variants ``a`` and ``b`` in the strata (per Δt and protocol) both have: a study
    stopped part-way has some variants on fewer tasks or seeds, and a mean over a different task set
    is not a comparison."""
    two = rows[rows.variant.isin([a, b])] if len(rows) else rows
    if two.empty or two.variant.nunique() < 2:  # (an empty table may have no columns at all)
        return two.iloc[:0]
    return _common_strata(two, [k for k in ("protocol", "dt_ms", *strata) if k in two])


def paired(rows: pd.DataFrame, primary: str, others: list[str], strata: list[str], aggregate) -> pd.DataFrame:
    """For each of ``others``, ``aggregate`` of it and ``primary`` over their shared strata, tagged
    ``against`` (the other's name): what every comparison sentence rests on."""
    frames = [aggregate(shared_strata(rows, primary, o, strata)).assign(against=o) for o in others if o != primary]
    frames = [f for f in frames if len(f)]
    return pd.concat(frames, ignore_index=True) if frames else aggregate(rows.iloc[:0]).assign(against="")


def paired_success(episodes: pd.DataFrame, primary: str, others: list[str]) -> pd.DataFrame:
    """:func:`success` of ``primary`` and each of ``others``, over the (task, training seed,
    evaluation seed) strata both have (final checkpoints only)."""
    ep = episodes[episodes.final.astype(bool)] if len(episodes) else episodes
    return paired(ep, primary, others, ["task", "seed", "eval_seed"], success)


def paired_error(rows: pd.DataFrame, primary: str, others: list[str], by: list[str] = KEY) -> pd.DataFrame:
    """:func:`over_seeds` of ``primary`` and each of ``others`` (``rows``: :func:`one_step_error`
    or :func:`error_ahead`), over the (task, training seed) cells both have."""
    return paired(rows, primary, others, ["task", "seed"], lambda r: over_seeds(r, by))


def best_mode(df: pd.DataFrame, lower_is_better: bool, by: tuple[str, ...] = ()) -> pd.DataFrame:
    """One row per (variant, Δt, ...): a fixed-Δt model at its better mode (direct or adjusted),
    so every comparison against a baseline gives it its best chance. On a tie (at its own Δt the
    two are one controller) direct wins, whatever order the rows came in."""
    if df.empty:
        return df
    # Descending mode puts "direct" before "adjusted" on equal values; stable keeps any other order.
    ordered = df.sort_values(["value", "mode"], ascending=[lower_is_better, False], na_position="last",
                             kind="stable")
    return ordered.drop_duplicates(["variant", "dt_ms", *by]).sort_values(["variant", *by, "dt_ms"]).reset_index(drop=True)


def success_under(success: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """The rows of :func:`success` under ``protocol``, each fixed-Δt model at its better mode."""
    sel = success[success.protocol == protocol] if len(success) else success
    return best_mode(sel, lower_is_better=False)


def learning_curves(pe: pd.DataFrame, episodes: pd.DataFrame, dt_ms: float, success_dt_ms: float) -> pd.DataFrame:
    """Held-out one-step error at ``dt_ms`` and success (at any step) at ``success_dt_ms`` against
    updates, per variant (curve variants), each checkpoint over the tasks and seeds every curve
    variant has there."""
    err = one_step_error(pe, final=False)
    curve = err.groupby("variant")["update"].nunique()  # only variants scored at several checkpoints
    err = err[np.isclose(err.dt_ms, dt_ms) & err["update"].notna() & err.variant.isin(curve[curve > 1].index)]
    err = _common_strata(err, ["update", "task", "seed"])
    err = best_mode(over_seeds(err, [*KEY, "update"]), True, ("update",)).assign(metric="one_step_error")
    if episodes.empty:
        return err
    ours = episodes[(episodes.protocol == "ours") & episodes["update"].notna()]
    curve = ours.groupby("variant")["update"].nunique()
    ours = _common_strata(ours[ours.variant.isin(curve[curve > 1].index)], ["update", "dt_ms", "task", "seed", "eval_seed"])
    suc = success(ours.assign(final=True), by=("protocol", "update"))
    suc = suc[np.isclose(suc.dt_ms.astype(float), success_dt_ms)]
    suc = best_mode(suc, False, ("update",)).assign(metric=HEADLINE)
    return pd.concat([err, suc.drop(columns=["protocol", "n"])], ignore_index=True)


def store_size(episodes: pd.DataFrame, sizes: dict[str, tuple[str, int]]) -> pd.DataFrame:
    """Success at any step (protocol ours, selected checkpoints) of each model against its training
    episodes: ``sizes`` maps a variant to (the model it repeats, its training episodes). Pooled over
    the control periods every size of a model was run at, each at its better mode, and over the
    (training seed, task) runs its smaller stores have (the whole store's other seeds left out)."""
    cols = ["model", "train_episodes", "periods_ms", "value", "ci_low", "ci_high", "n_seeds", "n_tasks", "n"]
    if episodes.empty:
        return pd.DataFrame(columns=cols)
    ep = episodes[(episodes.protocol == "ours") & episodes.final.astype(bool) & episodes.variant.isin(list(sizes))]
    ep = ep.assign(mode=ep["mode"].fillna("").replace("", "own"))
    rows = []
    for model in sorted({m for m, _ in sizes.values()}):
        mine = ep[ep.variant.isin([v for v, (m, _) in sizes.items() if m == model])]
        smaller = mine[mine.variant != model]
        if not smaller.empty:  # every size on the training seeds and tasks the smaller stores ran
            runs = set(zip(smaller.seed, smaller.task, strict=True))
            mine = mine[[r in runs for r in zip(mine.seed, mine.task, strict=True)]]
        if mine.empty:
            continue
        per = mine.groupby("variant").dt_ms.apply(lambda d: frozenset(np.round(d.astype(float), 6)))
        common = sorted(frozenset.intersection(*per))
        mine = mine[np.isin(np.round(mine.dt_ms.astype(float), 6), common)]
        means = mine.groupby(["variant", "dt_ms", "mode"])[HEADLINE].mean().rename("value").reset_index()
        best = best_mode(means, lower_is_better=False)
        mine = mine.merge(best[["variant", "dt_ms", "mode"]], on=["variant", "dt_ms", "mode"])
        pooled = success(mine.assign(dt_ms=0.0, mode="own"))
        for r in pooled.itertuples():
            rows.append({"model": model, "train_episodes": sizes[r.variant][1], "periods_ms": " ".join(f"{d:g}" for d in common),
                         "value": r.value, "ci_low": r.ci_low, "ci_high": r.ci_high, "n_seeds": r.n_seeds,
                         "n_tasks": r.n_tasks, "n": r.n})
    return pd.DataFrame(rows, columns=cols).sort_values(["model", "train_episodes"]).reset_index(drop=True)
