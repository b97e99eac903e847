"""A markdown summary of a prediction-error table.

Headline tables are at fixed physical horizons (the same time ahead at every Δt), each cell of a
predictor that is worse than ``hold`` marked ✗; skill scores say by how much. Latent models get
their readout's floor and their dynamics-only error side by side, and skill in their own latent
space. Confidence intervals over fewer than ``MIN_CI_EPISODES`` test episodes are refused and the
summary says so.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from evaluate.common.metrics import MIN_CI_EPISODES

WORSE = "✗"


def _predictor(df: pd.DataFrame) -> pd.Series:
    return df["model"] + df["mode"].where(df["mode"] == "", " (" + df["mode"] + ")")


def train_dts_ms(df: pd.DataFrame) -> set[float]:
    """Training Δt (ms) of the models in the table, read from their notes."""
    return {float(m) for note in df.note.dropna().unique() for m in re.findall(r"train_dt_ms=([0-9.eE+-]+)", note)}


def at_time(df: pd.DataFrame, metric: str, t_ms: float | None) -> pd.DataFrame:
    """Overall rows of ``metric`` ``t_ms`` ahead (nearest whole step, at least 1) or, with None, one step."""
    sel = df[(df.metric == metric) & (df.group.isin(["overall", "latent"]))].copy()
    steps = 1 if t_ms is None else np.maximum(1, np.round(t_ms / sel.dt_ms)).astype(int)
    sel = sel[sel.horizon == steps]
    sel["predictor"] = _predictor(sel)
    return sel


def _wide(sel: pd.DataFrame, marks: pd.DataFrame | None = None, digits: int = 3) -> pd.DataFrame:
    wide = sel.pivot_table(index="predictor", columns="dt_ms", values="value")
    text = wide.map(lambda v: "—" if pd.isna(v) else f"{v:.{digits}f}")
    if marks is not None:
        text = text.where(~marks.reindex_like(wide).fillna(False).astype(bool), text + f" {WORSE}")
    return text


def _columns(text: pd.DataFrame, train: set[float]) -> pd.DataFrame:
    text = text.copy()
    text.columns = [f"{c:g}*" if any(abs(c - t) < 1e-9 for t in train) else f"{c:g}" for c in text.columns]
    return text


def worse_than_hold(df: pd.DataFrame, t_ms: float | None) -> pd.DataFrame:
    """Boolean (predictor × Δt): frame RMSE above hold's at the same Δt and horizon."""
    sel = at_time(df, "frame_rmse", t_ms)
    wide = sel.pivot_table(index="predictor", columns="dt_ms", values="value")
    if "hold" not in wide.index:
        return wide.map(lambda _: False)
    return wide.gt(wide.loc["hold"], axis=1)


def _steps_line(df: pd.DataFrame, t_ms: float) -> str:
    sel = at_time(df, "frame_rmse", t_ms)[["dt_ms", "horizon", "horizon_ms"]].drop_duplicates().sort_values("dt_ms")
    off = [f"{r.dt_ms:g} ms: {r.horizon} steps = {r.horizon_ms:g} ms" for r in sel.itertuples()
           if abs(r.horizon_ms - t_ms) > 1e-6]
    missing = sorted(set(df.dt_ms.dropna()) - set(sel.dt_ms))
    line = "Nearest whole step: " + ("; ".join(off) if off else f"exactly {t_ms:g} ms at every Δt") + "."
    if missing:
        line += " Not scored (test episodes lack sequences this long): " + ", ".join(f"{m:g} ms" for m in missing) + "."
    return line


def _header(df: pd.DataFrame, train: set[float]) -> list[str]:
    eps = df[df.metric == "frame_rmse"].groupby("dt_ms").episodes.max()
    n = int(eps.max()) if len(eps) else 0
    scored = df.attrs.get("scored_split", "test")
    ci = (f"Confidence intervals: **refused** — {n} {scored} episode(s), fewer than {MIN_CI_EPISODES} (a bootstrap "
          "over so few clusters means nothing); see the table's `episodes` column." if n < MIN_CI_EPISODES else
          f"Intervals in the table: 95 % bootstrap over {n} {scored} episodes.")
    title = "test episodes" if scored == "test" else f"{scored} episodes: for choosing settings, not a result"
    return [f"# Prediction error on {', '.join(df.task.unique())} ({title})", "",
            "Overall frame RMSE in units of each dimension's training-split std; columns are Δt in ms "
            f"(* = a model's training Δt: {', '.join(f'{t:g} ms' for t in sorted(train)) or 'none'}). "
            f"{WORSE} = worse than `hold` at that Δt and horizon. Skill = 1 − err/err_ref (1 perfect, "
            "0 as good as the reference, < 0 worse).", "", ci, ""] + (
        ["A model's training Δt could not be scored: " + "; ".join(df.attrs["unscored_train_dt"]), ""]
        if df.attrs.get("unscored_train_dt") else [])


def _losses(df: pd.DataFrame, physical: list[float]) -> list[str]:
    lines = ["## Where each predictor loses to hold", ""]
    if "hold" not in set(df.model):
        # e.g. a study's model cell, whose references run once per task in a folder of their own
        return lines + ["`hold` was not scored here (see --references): nothing to compare with.", ""]
    for t in [None, *physical]:
        worse = worse_than_hold(df, t)
        label = "one step" if t is None else f"{t:g} ms ahead"
        for name, row in worse.iterrows():
            dts = [f"{c:g}" for c, bad in row.items() if bad]
            if dts:
                lines.append(f"- {name}, {label}: Δt = {', '.join(dts)} ms")
    return lines + (["", "No predictor loses to hold."] if len(lines) == 2 else []) + [""]


def _readout(df: pd.DataFrame) -> list[str]:
    models = df[df.kind != "reference"][["model", "kind"]].drop_duplicates()
    if not len(models):
        return []
    rows = []
    for m in models.itertuples():
        fit = df[(df.model == m.model) & df.metric.str.startswith("readout_") & df.dt_ms.isna()]
        if not df[df.model == m.model].metric.str.startswith("readout").any():  # it predicted observations
            rows.append({"model": m.model, "train": "n/a", "held-out": "n/a", "test (H = 0)":
                         f"n/a: {m.kind.upper()} decodes itself and H = 0 is the observed frame (0 by construction)"})
            continue
        get = dict(zip(fit.metric, fit.value, strict=True))
        h0 = df[(df.model == m.model) & (df.metric == "frame_rmse") & (df.group == "overall") & (df.horizon == 0)]
        notes = " ".join(fit.note.dropna())
        h0_text = "0 (anchored: frames are read relative to the observed start)" if "anchor=start" in notes \
            else f"{h0.value.mean():.3f}"
        rows.append({"model": m.model, "train": f"{get.get('readout_train_rmse', np.nan):.3f}",
                     "held-out": f"{get.get('readout_heldout_rmse', np.nan):.3f}", "test (H = 0)": h0_text})
    kind = sorted({n.split(";")[0] for n in df[df.metric == "readout_train_rmse"].note.dropna()})
    return ["## Readout error (encode then decode, no dynamics)", "",
            f"Readout {', '.join(kind) or ''}: fitted on part of the training episodes, checked on the rest "
            "(held-out), and on the test episodes at H = 0.", "", pd.DataFrame(rows).set_index("model").to_markdown(), ""]


def _latent(df: pd.DataFrame, t: float) -> list[str]:
    dyn = at_time(df, "frame_rmse_dynamics", t)
    if not len(dyn):
        return []
    floor = at_time(df, "readout_rmse", t).assign(predictor=lambda d: d.predictor + " readout floor")
    lines = [f"## Latent models {t:g} ms ahead: dynamics-only error vs the readout's floor", "",
             "Dynamics only = readout of the prediction vs readout of the encoded truth; floor = readout of the "
             "encoded truth vs the truth (what the readout alone costs on those states).", "",
             _columns(_wide(pd.concat([dyn, floor])), train_dts_ms(df)).to_markdown(), ""]
    for ref in ("hold", "cv"):
        sk = at_time(df, f"latent_skill_{ref}", t)
        if len(sk):
            name = "latent hold (the encoding of the start)" if ref == "hold" else "latent constant velocity"
            lines += [f"Latent skill vs {name}:", "", _columns(_wide(sk, digits=2), train_dts_ms(df)).to_markdown(), ""]
    return lines


def markdown_summary(df: pd.DataFrame, physical_ms: list[float] = (50.0, 100.0, 250.0)) -> str:
    physical = [float(t) for t in physical_ms]
    train = train_dts_ms(df)
    lines = _header(df, train)
    for t in physical:
        sel = at_time(df, "frame_rmse", t)
        if not len(sel):
            continue
        lines += [f"## {t:g} ms ahead", "", _steps_line(df, t), "",
                  _columns(_wide(sel, worse_than_hold(df, t)), train).to_markdown(), ""]
        for ref, name in (("hold", "hold"), ("cv", "constant-velocity")):
            sk = at_time(df, f"frame_skill_{ref}", t)
            sk = sk[sk.model != name]
            if len(sk):
                lines += [f"Skill vs {name}:", "", _columns(_wide(sk, digits=2), train).to_markdown(), ""]
    one = at_time(df, "frame_rmse", None)
    lines += ["## One step (step horizon: different times ahead at each Δt)", "",
              _columns(_wide(one, worse_than_hold(df, None)), train).to_markdown(), ""]
    lines += _losses(df, physical)
    lines += _latent(df, physical[len(physical) // 2] if physical else 100.0)
    lines += _readout(df)
    return "\n".join(lines)
