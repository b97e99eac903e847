"""``python -m tawm_data.verify STORE``: check a store's invariants and its sha256 manifest."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tyro

from tawm_data.common.errors import UserError, cli_main
from tawm_data.storage.integrity import verify
from tawm_data.storage.store import Store


@dataclass
class VerifyConfig:
    """Check a tawm store: row counts, episode ends, holds, NaN actions, schema, sha256 manifest."""

    store: tyro.conf.Positional[Path]
    """The store to check."""


@cli_main
def main() -> None:
    cfg = tyro.cli(VerifyConfig)
    if not cfg.store.exists():
        raise UserError(f"{cfg.store} does not exist: give the path of a store made by tawm_data.collect")
    store = Store(cfg.store, checked=False)  # report problems, do not refuse
    problems = verify(store)
    if problems:
        for p in problems:
            print(f"FAIL {cfg.store}: {p}")
        raise SystemExit(1)
    print(f"OK {cfg.store}: {store.n_episodes} episodes, {store.n_rows} rows, task {store.task}, "
          f"h = {store.physics_dt * 1000:g} ms, manifest matches")


if __name__ == "__main__":
    main()
