"""Named configurations (``python -m tawm_models.train --config NAME``): several TrainConfig
fields set at once, each to what a reference runs (docs/training.md lists them).

- ``default``: the project's own defaults (nothing set).
- ``tdmpc2``: the fixed-Δt baseline as nicklashansen/tdmpc2 trains it on Meta-World (25 ms steps, 5 M model).
- ``authors``: edm-wang/TAWM as run: the 5 M model, Euler, τ = log10 Δt + 5 and the raw Δt input from
  the paper's Δt, no renormalisation, one Δt per episode on a curriculum of control periods
  10-200 → 300 → 500 ms, their entropy term; the store needs sequences up to 500 ms (:func:`check_store`).
- ``paper``: ``authors`` with the paper's RK4 (Eq. 4).

A field a configuration sets may be left out or given the configuration's value (or one of its
:data:`ALTERNATIVES`); any other value is refused in one line.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from tawm_data.common.errors import UserError
from tawm_data.common.units import format_ms

_FIVE_M = {"arch.preset": 5}
_AUTHORS: dict[str, Any] = {
    "model": "tawm", **_FIVE_M, "arch.integrator": "euler", "arch.tau": "log10", "arch.dt_input": "raw",
    "arch.dt_unit": "paper", "arch.latent_norm": "authors", "arch.reward_input": "latent-action",
    "dt.sampler": "curriculum", "dt.low": 0.01, "dt.high": 0.5, "dt.curriculum_high": [0.2, 0.3],
    "dt.per": "episode",
    "learner.entropy": "authors", "learner.discount_per": "step", "learner.reward": "end",
    "learner.consistency_coef": 20.0, "learner.consistency_dt_power": 0.0, "learner.frame_coef": 0.0,
}
CONFIGS: dict[str, dict[str, Any]] = {
    "default": {},
    "tdmpc2": {"model": "fixed", "dt.fixed": 0.025, **_FIVE_M, "arch.reward_input": "latent-action",
               "learner.entropy": "scaled", "learner.discount_per": "step", "learner.reward": "end",
               "learner.consistency_coef": 20.0, "learner.consistency_dt_power": 0.0, "learner.frame_coef": 0.0},
    "authors": _AUTHORS,
    "paper": {**_AUTHORS, "arch.integrator": "rk4-paper"},
}
"""What each named configuration sets (dotted TrainConfig field paths; seconds for times)."""

ALTERNATIVES: dict[tuple[str, str], tuple[Any, ...]] = {("authors", "dt.per"): ("period",), ("paper", "dt.per"): ("period",)}
"""Values a configuration accepts instead of its own (their buffer's episodes at their own Δt)."""

TIME_FIELDS = {"dt.fixed", "dt.low", "dt.high", "dt.curriculum_high"}


def _get(cfg: Any, path: str) -> Any:
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def _set(cfg: Any, path: str, value: Any) -> Any:
    head, _, rest = path.partition(".")
    return replace(cfg, **{head: _set(getattr(cfg, head), rest, value) if rest else value})


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b) \
            and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, (int, float)) and isinstance(b, (int, float)) and abs(a - b) <= 1e-12
    return a == b


def flag(path: str) -> str:
    """The command-line spelling of a field path (tyro: dashes for underscores)."""
    return "--" + path.replace("_", "-")


def show(path: str, value: Any) -> str:
    if path in TIME_FIELDS:
        return " ".join(format_ms(v) for v in value) if isinstance(value, (list, tuple)) else format_ms(value)
    return " ".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)


def given_flags(argv: list[str]) -> set[str]:
    """The options named on a command line, spelled as :func:`flag` spells them."""
    return {a.split("=", 1)[0].replace("_", "-") for a in argv if a.startswith("--")}


def apply_config(cfg: Any, given: set[str] | frozenset[str] = frozenset()) -> Any:
    """``cfg`` with its named configuration (``cfg.config``) applied; a one-line UserError when
    an option contradicts it: a field off its project default, or named in ``given`` (the
    command line's options, so that an explicit project-default value is caught too), with a
    value other than the configuration's. Applying twice changes nothing."""
    name = cfg.config
    if name not in CONFIGS:
        raise UserError(f"unknown --config {name!r}: use one of {', '.join(CONFIGS)}")
    base = type(cfg)()
    for path, want in CONFIGS[name].items():
        have = _get(cfg, path)
        if _same(have, want) or have in ALTERNATIVES.get((name, path), ()):
            continue
        if flag(path) in given or not _same(have, _get(base, path)):
            raise UserError(f"--config {name} sets {flag(path)} {show(path, want)}, which {flag(path)} "
                            f"{show(path, have)} contradicts: drop that option, or use --config default")
        cfg = _set(cfg, path, type(have)(want) if isinstance(have, (list, tuple)) else want)
    return cfg


def check_store(cfg: Any, available_k: Any, physics_dt: float, horizon: int, path: Any) -> None:
    """A named time-aware configuration refuses a store whose exact sequences stop well short of
    its Δt range (the sampler would silently snap every longer draw down to the longest there)."""
    if cfg.config not in ("authors", "paper") or len(available_k) == 0:
        return
    top = float(max(available_k)) * physics_dt
    if top < 0.9 * cfg.dt.high:
        raise UserError(
            f"--config {cfg.config} trains on control periods up to {format_ms(cfg.dt.high)}, but {path} has exact "
            f"{horizon}-step sequences only up to {format_ms(top)}: record one with long holds, e.g. python -m "
            "tawm_data.collect --physics-dt 2.5ms --schedule loguniform --max-hold 2s --episode-length 10s --out PATH")


def table() -> list[tuple[str, str, str]]:
    """(configuration, option, value) rows, for docs and tests."""
    return [(name, flag(p), show(p, v)) for name, sets in CONFIGS.items() for p, v in sets.items()]

