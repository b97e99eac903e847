"""Held-out validation losses of training runs against updates and training episodes.

    python scripts/learning_curve.py runs/lc-tawm-n12 runs/lc-tawm-n37 runs/main-tawm-lever-pull-v3

prints, per run, the number of training episodes (``--train-episodes`` or the whole training
split) and each validation metric at every checkpoint; runs meant for one curve should share their
store, split and validation episodes (the trainer's --train-episodes keeps them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import tyro

from tawm_data.common.errors import UserError, cli_main
from tawm_models.checkpoint import load_checkpoint


@dataclass
class CurveConfig:
    """Print held-out losses of runs against updates and training episodes."""

    runs: tyro.conf.Positional[list[Path]]
    """Run folders of python -m tawm_models.train."""
    metrics: list[str] = field(default_factory=lambda: ["model_loss", "consistency_vs_spread", "reward_r2"])
    """Validation metrics to show."""


def curve(cfg: CurveConfig) -> pd.DataFrame:
    rows = []
    for run in cfg.runs:
        if not (run / "metrics.csv").exists():
            raise UserError(f"{run} has no metrics.csv: give run folders of python -m tawm_models.train")
        info = load_checkpoint(run)["dataset"]
        n = len(info.get("trained_on", info["split"]["train"]))
        df = pd.read_csv(run / "metrics.csv")
        df = df[(df.split == "val") & df.metric.isin(cfg.metrics)]
        rows.append(df.assign(run=run.name, train_episodes=n))
    table = pd.concat(rows).pivot_table(index=["run", "train_episodes", "update"], columns="metric", values="value")
    return table.reset_index().sort_values(["train_episodes", "update"])


@cli_main
def main() -> None:
    print(curve(tyro.cli(CurveConfig)).to_string(index=False, float_format=lambda v: f"{v:.4f}"))


if __name__ == "__main__":
    main()
