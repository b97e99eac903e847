"""The study's entry point: ``python -m evaluate.study --profile smoke|default|paper-regime|paper``."""

from __future__ import annotations

import tyro

from evaluate.study.config import StudyConfig
from evaluate.study.runner import run
from tawm_data.common.errors import cli_main


@cli_main
def main() -> None:
    cfg = tyro.cli(StudyConfig)
    res = run(cfg)
    if cfg.list:
        return
    counts: dict[str, int] = {}
    for s in res["status"].values():
        counts[s["status"]] = counts.get(s["status"], 0) + 1
    print(f"report: {res['report']}; tables: {res['tables']}; figures: {res['figures']} "
          f"[cells: {', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}; ran {res['executed']}]")
