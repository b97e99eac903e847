"""What a study runs: its tasks, seeds, model variants and each stage's command-line arguments.

A profile is data only: every stage is called with an argument list its own CLI would accept, so
an option added to a stage (a named configuration of the trainer, an offline recipe, a new grid)
reaches the study by editing a list here, never the runner. A variant whose option does not exist
yet names what it ``requires``; its cells are listed as not available (never faked) until the
option parses, and then they run with no further edit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from tawm_data.collect import DEFAULT_TASKS
from tawm_data.common.errors import UserError

Role = Literal["time-aware", "baseline", "mts3"]
PAPER_TASKS = ("assembly-v3", "basketball-v3", "box-close-v3", "faucet-open-v3", "hammer-v3", "handle-pull-v3",
               "lever-pull-v3", "pick-out-of-hole-v3", "sweep-into-v3")
"""The paper's nine Meta-World tasks (§5), under their v3 names."""


LONG_HOLDS = ("--physics-dt", "2.5ms", "--schedule", "loguniform", "--max-hold", "2s", "--episode-length", "10s",
              "--seed", "0")
"""The long-hold store's recipe (as tawm_models.presets.check_store names it), without --episodes."""


@dataclass(frozen=True)
class Variant:
    """One trained model kind: its trainer arguments and its part in the three questions."""

    name: str
    """Label in every table (e.g. tawm-euler, fixed-25ms)."""
    train_args: tuple[str, ...]
    """Arguments of python -m tawm_models.train that make this variant (added to the profile's)."""
    role: Role
    """time-aware, baseline (fixed Δt) or mts3."""
    train_dt_ms: float | None = None
    """A baseline's (or MTS3's) training Δt, ms."""
    requires: str = ""
    """The issue or option this variant needs that may not exist yet; empty: it exists."""
    closed_loop: bool = True
    """Evaluated in the closed loop."""
    value_from: str = ""
    """For MTS3: the variant whose checkpoint (same task and seed) gives the planner its reward,
    value and policy (evaluate.closed_loop --mts3 PATH --mts3-value PATH; the paper's App. D)."""
    curve: bool = False
    """Scored at every checkpoint for the learning curves (question 3)."""
    pe_grid: tuple[str, ...] = ()
    """Its own prediction-error grid (default: the profile's)."""
    store: str = "main"
    """The store it trains on: the profile's main one, or one of Profile.stores by name."""
    scored_on: str = ""
    """The store its prediction error is scored on (default: its training store); another store's
    test episodes are scored with --allow-other-store."""
    closed_loop_grid: tuple[str, ...] = ()
    """Its own closed-loop grid for protocol ours (default: the profile's)."""
    ours_args: tuple[str, ...] = ()
    """Closed-loop arguments appended to the profile's for protocol ours (later values win)."""
    paper_args: tuple[str, ...] = ()
    """Closed-loop arguments appended to the profile's for protocol tawm-paper."""
    model_from: str = ""
    """Another variant whose trained run (and selected checkpoint) this one plans with: closed loops only."""
    seeds: tuple[int, ...] = ()
    """Its training seeds (default: the profile's)."""
    subset_of: str = ""
    """The variant it repeats on fewer training episodes (--train-episodes): a point of question 3's curve over store size."""


@dataclass(frozen=True)
class Profile:
    """A whole study: every cell follows from these lists."""

    name: str
    description: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    """Training seeds (each variant × task is trained once per seed)."""
    collect_args: tuple[str, ...]
    """Arguments of python -m tawm_data.collect, besides --task and --out."""
    train_args: tuple[str, ...]
    """Arguments of python -m tawm_models.train common to every variant."""
    variants: tuple[Variant, ...]
    pe_args: tuple[str, ...]
    """Arguments of python -m evaluate.prediction_error (grid, samples, horizon)."""
    closed_loop_args: dict[str, tuple[str, ...]]
    """Arguments of python -m evaluate.closed_loop per protocol (ours, tawm-paper)."""
    curve_pe_args: tuple[str, ...]
    """Prediction-error arguments at the intermediate checkpoints (learning curves)."""
    curve_closed_loop_args: tuple[str, ...]
    """Closed-loop arguments (protocol ours) at the intermediate checkpoints."""
    primary: str = "tawm-euler"
    """The time-aware variant the answer sentences are about."""
    reference_baseline: str = "fixed-25ms"
    """The baseline at the default rate (docs/design.md §1: the paper's baseline acts every 25 ms)."""
    reference_dt_ms: float = 25.0
    first: tuple[str, ...] = ("tawm-euler", "fixed-25ms")
    """Variants run for every seed before any other variant starts (cells.plan): the comparison
    all three questions rest on, so a part-way study has its intervals over seeds first."""
    rk4: str = "tawm-rk4-paper"
    authors: str = "tawm-authors"
    """The variant trained as the authors' code runs (--config authors): beside their logged Euler
    row as well as the primary, since that row is their configuration's."""
    time_consistency: tuple[str, ...] = ("tawm-euler-discount-per-step", "tawm-euler-integrated-reward")
    """Variants compared with the primary (the default: discount per second, end-of-window reward):
    the authors' per-step discount, and the reward integrated over the held window."""
    stores: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Further stores by name: collect arguments besides --task and --out, recorded as
    <task>-<name>.zarr just before the first variant that trains on it."""
    paper_protocol_variants: tuple[str, ...] | None = None
    """Variants evaluated with --protocol tawm-paper too (None: every closed-loop variant)."""
    select_args: tuple[str, ...] = ()
    """Arguments of python -m evaluate.closed_loop.select (besides --run): each TD-MPC2-style run's
    controller checkpoint is chosen on validation seeds and the closed loop plans with it (MTS3
    with its value run's). Empty: the closed loop uses the final checkpoint."""
    spectral_args: tuple[str, ...] = ()
    """Arguments of python -m evaluate.spectral (besides --store, --out) run on each task's main
    store; empty: no spectral cells."""
    ablations_in: str = ""
    """The profile whose variants take the authors' configuration apart one change at a time (its verdict is quoted)."""
    published: str = "docs"
    """Where this profile's committed answer lives (``--publish``), relative to the repository root."""
    factors: tuple[tuple[str, str, str, str], ...] = ()
    """(cause, factor, variant with it, variant without it): pairs differing in that factor alone; cause is one of
    data, recipe, planner, dynamics (evaluate.study.verdict)."""
    cost: str = field(default="", compare=False)
    """Measured or estimated cost on the development machine (README)."""


def _variants(mts3: tuple[str, ...], mts3_grid: tuple[str, ...], long_grid: tuple[str, ...],
              long_cl_grid: tuple[str, ...]) -> tuple[Variant, ...]:
    """The grid of the paper (§5) plus MTS3 (App. D) and the time-consistency options,
    in the order a study runs them: the comparison every question needs (time-aware Euler against
    the 25 ms baseline) first, the dearest (the authors' preset-5 configuration) last, so a study
    stopped part-way has answered as much as its time allowed."""
    return (
        Variant("tawm-euler", ("--model", "tawm", "--arch.integrator", "euler"), "time-aware", curve=True),
        Variant("fixed-25ms", ("--model", "fixed", "--dt.fixed", "25ms"), "baseline", 25.0, curve=True),
        Variant("fixed-5ms", ("--model", "fixed", "--dt.fixed", "5ms"), "baseline", 5.0),
        Variant("fixed-50ms", ("--model", "fixed", "--dt.fixed", "50ms"), "baseline", 50.0),
        Variant("tawm-rk4-paper", ("--model", "tawm", "--arch.integrator", "rk4-paper"), "time-aware"),
        Variant("mts3", ("--model", "mts3", "--dt.fixed", "2.5ms", *mts3), "mts3", 2.5, value_from="fixed-25ms",
                pe_grid=mts3_grid),
        # The time-consistency options (tawm_models.config.LearnerConfig).
        # The default discounts per second; the authors' per-step discount is the variant.
        Variant("tawm-euler-discount-per-step", ("--model", "tawm", "--learner.discount-per", "step"),
                "time-aware", requires="--learner.discount-per step"),
        Variant("tawm-euler-integrated-reward", ("--model", "tawm", "--learner.reward", "integrated"),
                "time-aware", requires="--learner.reward integrated"),
        # edm-wang/TAWM as run: control periods 10-500 ms, so it trains on the long-hold store (h = 2.5 ms,
        # hence its own grids of multiples of 2.5 ms).
        Variant("tawm-authors", ("--config", "authors"), "time-aware", requires="--config authors",
                store="long-holds", pe_grid=long_grid, closed_loop_grid=long_cl_grid),
    )


_SCORING = ("--readout-anchor", "start", "--quaternion-error", "up-to-sign")
"""evaluate.prediction_error's defaults named, so that prediction cells scored an older way are never
reused: latent models' frames read relative to the observed start frame (since the offline recipe), object
orientations scored up to the quaternion's sign (since study version 5's record of 357 cells,
whose lever-pull errors counted the sign jumps of Meta-World's lever quaternion)."""

def _store_sizes(sizes: tuple[int, ...], loop: tuple[str, ...], *variants: Variant) -> tuple[Variant, ...]:
    """Each variant again on fewer training episodes (same validation and test episodes), training
    seed 0 on every task: three seeds would triple the dearest part of a profile (docs/study.md)."""
    return tuple(Variant(f"{v.name}-{n}ep", (*v.train_args, "--train-episodes", str(n)), v.role, v.train_dt_ms,
                         ours_args=loop, subset_of=v.name, store=v.store,
                         scored_on="main" if v.store != "main" else "", seeds=(0,))
                 for n in sizes for v in variants)


_DEFAULT_SIZES = (9, 19, 38)
"""The default store's curve over store size: an eighth, a quarter and half of its 75 training episodes."""

_TINY_ARCH = ("--arch.enc-dim", "32", "--arch.mlp-dim", "32", "--arch.latent-dim", "16", "--arch.num-q", "2")
_TINY_MPPI = ("--mppi.iterations", "1", "--mppi.num-samples", "16", "--mppi.num-elites", "4",
              "--mppi.num-pi-trajs", "2")

SMOKE = Profile(
    name="smoke",
    description="every stage and cell kind with tiny budgets (one task, one seed): checks the pipeline, answers nothing",
    tasks=("lever-pull-v3",),
    seeds=(0,),
    collect_args=("--episodes", "6", "--physics-dt", "2.5ms", "--seed", "0"),
    # A 6-episode store cannot give every behaviour kind to every split nor 5 validation episodes:
    # the smoke profile checks the pipeline, so it asks the trainer for a plain split by name.
    train_args=("--updates", "4", "--batch-size", "8", "--checkpoint-every", "2", "--log-every", "2",
                "--val-batches", "1", "--min-val-episodes", "1", "--no-every-kind", *_TINY_ARCH),
    variants=_variants(("--mts3.window", "3", "--mts3.sequence-windows", "2", "--mts3.latent-obs-dim", "8",
                        "--batch-size", "4"), ("2.5ms", "5ms"), ("5ms", "25ms", "50ms"), ("5ms", "25ms", "50ms")),
    stores={"long-holds": (*LONG_HOLDS, "--episodes", "4")},
    pe_args=("--dt-grid", "5ms", "25ms", "50ms", "--samples", "8", "--horizon", "2", *_SCORING),
    closed_loop_args={
        "ours": ("--dt-grid", "5ms", "25ms", "50ms", "--episodes", "2", "--episode-length", "0.1s", *_TINY_MPPI),
        "tawm-paper": ("--dt-grid", "1ms", "2.5ms", "5ms", "--episodes", "2", "--paper-steps", "2", *_TINY_MPPI),
    },
    curve_pe_args=("--dt-grid", "25ms", "--samples", "8", "--horizon", "1", *_SCORING),
    curve_closed_loop_args=("--dt-grid", "25ms", "--episodes", "2", "--episode-length", "0.1s", *_TINY_MPPI),
    select_args=("--episodes", "1", "--dt-grid", "25ms", "--episode-length", "0.1s"),
    spectral_args=("--dt-grid", "5ms", "25ms", "--bootstrap", "10", "--segment", "0.5s", "--no-figures"),
)

_GRID = ("1ms", "2.5ms", "5ms", "10ms", "20ms", "25ms", "30ms", "50ms")
"""The paper's grid read as control periods (docs/design.md §1), plus the baseline's own 25 ms."""
_LONG_GRID = ("2.5ms", "5ms", "10ms", "20ms", "25ms", "30ms", "50ms")
"""The grid without 1 ms, for the long-hold store (h = 2.5 ms)."""

_OFFLINE_MPPI = ("--mppi.prior-coef", "300", "--mppi.prior-mean-traj")
"""The offline planning terms: returns penalised by the distance to the prior's action, and
the prior's own mean plan always a candidate (tawm_models.planner.MPPIConfig)."""
_CPU_MPPI = ("--mppi.iterations", "2", "--mppi.num-samples", "128", "--mppi.num-elites", "16",
             "--mppi.num-pi-trajs", "8", *_OFFLINE_MPPI)
"""MPPI at 1/12 of TD-MPC2's samples × iterations (6 × 512): the settings the README's closed-loop
table was measured with (mean success 0.843 over the default tasks at 10-50 ms, seed-0 models)."""
_SELECT = ("--seeds", "1", "--episodes", "20")
"""Controller checkpoint chosen by the prior's success on validation seed 1 at 10-50 ms (the
selection the README's table uses); every closed loop below reports other seeds."""

_DEFAULT_VARIANTS = _variants(("--mts3.window", "11", "--mts3.sequence-windows", "8", "--batch-size", "64"),
                              ("2.5ms", "5ms", "10ms", "25ms", "50ms"), _LONG_GRID, ())

DEFAULT = Profile(
    name="default",
    description="the three default tasks, 3 seeds, preset-1 models (the authors' configuration: preset 5): the committed answer",
    tasks=tuple(DEFAULT_TASKS),
    seeds=(0, 1, 2),
    # 100 episodes: the trainer's stratified 0.75/0.05/0.2 split needs them for 5 validation and
    # 20 test episodes with every behaviour kind in each (tawm_data.collect's default).
    collect_args=("--episodes", "100", "--seed", "0"),
    # 3 000 updates: the main job's budget, which the offline recipe's targets were met with; at 2 000 the
    # handle-pull prior's validation success was 0.26 (0.77 at 3 000).
    train_args=("--updates", "3000", "--checkpoint-every", "500", "--batch-size", "256"),
    variants=(*_DEFAULT_VARIANTS,
              *_store_sizes(_DEFAULT_SIZES, (), *(v for v in _DEFAULT_VARIANTS if v.name in ("tawm-euler", "fixed-25ms")))),
    # 100 as the main store, for the same reason (40 gave 3 validation episodes: every authors run refused).
    stores={"long-holds": (*LONG_HOLDS, "--episodes", "100")},
    pe_args=("--dt-grid", *_GRID, "--samples", "256", *_SCORING),
    closed_loop_args={
        "ours": ("--dt-grid", "5ms", "25ms", "50ms", "--episodes", "20", "--seeds", "2", "--episode-length", "2.5s",
                 *_CPU_MPPI),
        "tawm-paper": ("--dt-grid", "paper", "--episodes", "10", "--seeds", "2", *_CPU_MPPI),
    },
    curve_pe_args=("--dt-grid", "5ms", "25ms", "50ms", "--samples", "256", *_SCORING),
    curve_closed_loop_args=("--dt-grid", "25ms", "--episodes", "10", "--seeds", "2", "--episode-length", "2.5s",
                            *_CPU_MPPI),
    paper_protocol_variants=("tawm-euler", "tawm-rk4-paper", "tawm-authors", "fixed-25ms"),
    select_args=_SELECT,
    ablations_in="paper-regime",
)

PAPER = Profile(
    name="paper",
    description="the paper's nine tasks and Δt grid, 3 seeds, preset-5 models: sized for a GPU or a Dask cluster",
    tasks=PAPER_TASKS,
    seeds=(0, 1, 2),
    collect_args=("--episodes", "200", "--seed", "0"),
    train_args=("--updates", "100000", "--checkpoint-every", "10000", "--batch-size", "256", "--arch.preset", "5"),
    variants=_variants(("--mts3.window", "11", "--mts3.sequence-windows", "8", "--batch-size", "64"),
                       ("2.5ms", "5ms", "10ms", "25ms", "50ms"), _LONG_GRID, _LONG_GRID),
    stores={"long-holds": (*LONG_HOLDS, "--episodes", "200")},
    pe_args=("--dt-grid", *_GRID, "--samples", "1024", *_SCORING),
    closed_loop_args={
        "ours": ("--dt-grid", *_GRID, "--episodes", "10", "--seeds", "2", "--episode-length", "2.5s", *_OFFLINE_MPPI),
        "tawm-paper": ("--dt-grid", "paper", "--episodes", "10", "--seeds", "2", *_OFFLINE_MPPI),
    },
    curve_pe_args=("--dt-grid", "5ms", "25ms", "50ms", "--samples", "512", *_SCORING),
    curve_closed_loop_args=("--dt-grid", "25ms", "--episodes", "10", "--seeds", "2", "--episode-length", "2.5s",
                            *_OFFLINE_MPPI),
    select_args=_SELECT,
)

PERIODS = ("10ms", "25ms", "50ms", "100ms", "200ms", "300ms", "500ms")
"""The paper's regime as control periods (docs/design.md §1: 10 × the paper's Δt 1-50 ms) and the 25 ms baseline."""
PERIOD_STORE = ("--physics-dt", "2.5ms", "--schedule", "period", "--period-draw", "choice", "--periods", *PERIODS,
                "--decisions", "100", "--episode-length", "2.5s", "--episodes", "200", "--seed", "0")
"""One control period per episode, a new action at each (the authors' agents' data), 100 decisions
but at least 2.5 s; the periods of the closed loop's grid, so every one has held-out sequences."""
FIXED_25MS_STORE = ("--physics-dt", "2.5ms", "--schedule", "fixed", "--max-hold", "25ms", "--decisions", "100",
                    "--episode-length", "2.5s", "--episodes", "200", "--seed", "0")
"""What a 25 ms agent collects for itself: the same behaviours, every action held 25 ms."""
_REGIME_LOOP = ("--decisions", "100", "--episode-length", "2.5s", "--physics-dt", "2.5ms")
_REGIME_PE = ("--dt-grid", "2.5ms", *PERIODS, "--samples", "256", *_SCORING, "--offset-removed")

_TDMPC2_PLANNER = ("--mppi.iterations", "6", "--mppi.num-samples", "512", "--mppi.num-elites", "64",
                   "--mppi.num-pi-trajs", "24", "--mppi.prior-coef", "0", "--mppi.no-prior-mean-traj")
"""TD-MPC2's planner as the authors' config runs it: 12x our CPU budget, no offline terms."""
_TDMPC2_OURS = (*_TDMPC2_PLANNER, "--dt-grid", "25ms", "100ms", "200ms", "500ms", "--episodes", "10")
_TDMPC2_PAPER = (*_TDMPC2_PLANNER, "--dt-grid", "2.5ms", "10ms", "20ms", "50ms", "--episodes", "10")
_AUTHORS_CODE = ("--config", "authors", "--learner.bc-coef", "0", "--dt.curriculum-updates", "200", "400",
                 "--dt.per", "period")
"""edm-wang/TAWM as its code runs: no behaviour cloning, the curriculum's raises at their 100k and
200k of 1.5M updates scaled to 3 000, so it reaches 500 ms before it is scored there."""
_EULER_REGIME = ("--model", "tawm", "--arch.integrator", "euler", "--dt.low", "10ms", "--dt.high", "500ms",
                 "--dt.per", "period")
_FIXED_25 = ("--model", "fixed", "--dt.fixed", "25ms")
_OWN_PERIOD = ("--dt.per", "period")
"""On the paper-regime store every model trains on the episodes at its own period, from their decisions
(docs/decisions.md: drawn per sample, the prior learned long holds' actions and scored 0)."""

_SIZES = (19, 38, 75)
"""Training episodes of question 3's curve over store size on the paper-regime stores: an eighth, a
quarter and half of a store's 150 (its full size is the variant itself): the time-aware model on the
paper-regime store, the 25 ms baseline on its own fixed-rate store."""
_SIZE_LOOP = ("--dt-grid", "25ms", "100ms", "200ms")


_REGIME_EULER = Variant("tawm-euler", _EULER_REGIME, "time-aware", curve=True)
_OWN_STORE = Variant("fixed-25ms-own-store", _FIXED_25, "baseline", 25.0, store="fixed-25ms", scored_on="main")

PAPER_REGIME = Profile(
    name="paper-regime",
    published="docs/paper-regime",
    description="control periods 10-500 ms (the paper's Δt 1-50 ms): the three default tasks, 3 seeds, one period per episode",
    tasks=tuple(DEFAULT_TASKS),
    seeds=(0, 1, 2),
    collect_args=PERIOD_STORE,
    train_args=("--updates", "3000", "--checkpoint-every", "500", "--batch-size", "256"),
    variants=(
        _REGIME_EULER,
        Variant("fixed-25ms", (*_FIXED_25, *_OWN_PERIOD), "baseline", 25.0, curve=True),
        Variant("fixed-100ms", ("--model", "fixed", "--dt.fixed", "100ms", *_OWN_PERIOD), "baseline", 100.0),
        _OWN_STORE,
        # The authors' configuration as their code runs it, then one change at a time (seed 0).
        Variant("tawm-authors-code", _AUTHORS_CODE, "time-aware", ours_args=_TDMPC2_OURS, paper_args=_TDMPC2_PAPER,
                seeds=(0,)),
        Variant("tawm-authors-code-our-planner", (), "time-aware", model_from="tawm-authors-code", seeds=(0,)),
        Variant("tawm-authors-code-bc", ("--config", "authors", "--dt.curriculum-updates", "200", "400", "--dt.per",
                                         "period"), "time-aware", seeds=(0,)),
        # log-uniform holds have no one period per episode: a Δt drawn per episode, the configuration's own
        Variant("tawm-authors-code-long-holds", _AUTHORS_CODE[:-2], "time-aware", store="long-holds",
                scored_on="main", seeds=(0,)),
        Variant("tawm-euler-authors-dynamics", (*_EULER_REGIME, "--arch.tau", "log10", "--arch.latent-norm", "authors",
                                                "--arch.dt-input", "raw", "--arch.dt-unit", "paper"),
                "time-aware", seeds=(0,)),
        # two seeds: it adds no training, only closed loops on the primary's runs
        Variant("tawm-euler-tdmpc2-planner", (), "time-aware", model_from="tawm-euler", ours_args=_TDMPC2_OURS,
                seeds=(0, 1)),
        # The same two changes from the configuration with behaviour cloning, whose prior is not 0 offline.
        Variant("tawm-authors-code-bc-tdmpc2-planner", (), "time-aware", model_from="tawm-authors-code-bc",
                ours_args=_TDMPC2_OURS, seeds=(0,)),
        Variant("tawm-authors-code-bc-long-holds", ("--config", "authors", "--dt.curriculum-updates", "200", "400"),
                "time-aware", store="long-holds", scored_on="main", seeds=(0,)),
        *_store_sizes(_SIZES, _SIZE_LOOP, _REGIME_EULER, _OWN_STORE),
    ),
    stores={"fixed-25ms": FIXED_25MS_STORE, "long-holds": (*LONG_HOLDS, "--episodes", "200")},
    pe_args=_REGIME_PE,
    closed_loop_args={
        "ours": ("--dt-grid", *PERIODS, "--episodes", "20", "--seeds", "2", *_REGIME_LOOP, *_CPU_MPPI),
        "tawm-paper": ("--dt-grid", "paper", "--episodes", "10", "--seeds", "2", *_CPU_MPPI),
    },
    curve_pe_args=("--dt-grid", "25ms", "100ms", "500ms", "--samples", "256", *_SCORING, "--offset-removed"),
    curve_closed_loop_args=("--dt-grid", "100ms", "--episodes", "10", "--seeds", "2", *_REGIME_LOOP, *_CPU_MPPI),
    paper_protocol_variants=("tawm-euler", "fixed-25ms", "fixed-100ms", "fixed-25ms-own-store", "tawm-authors-code"),
    select_args=("--seeds", "1", "--episodes", "10", "--dt-grid", *PERIODS, "--decisions", "100",
                 "--episode-length", "2.5s"),
    authors="tawm-authors-code",
    time_consistency=(),
    spectral_args=("--dt-grid", "2.5ms", *PERIODS, "--no-figures"),
    factors=(("planner", "planner: TD-MPC2's 6 × 512 against ours", "tawm-authors-code",
              "tawm-authors-code-our-planner"),
             ("planner", "planner, our recipe", "tawm-euler-tdmpc2-planner", "tawm-euler"),
             ("recipe", "behaviour cloning", "tawm-authors-code-bc", "tawm-authors-code-our-planner"),
             ("data", "data: the long-hold store against one period per episode", "tawm-authors-code-long-holds",
              "tawm-authors-code-our-planner"),
             ("planner", "planner, with behaviour cloning", "tawm-authors-code-bc-tdmpc2-planner",
              "tawm-authors-code-bc"),
             ("data", "data, with behaviour cloning", "tawm-authors-code-bc-long-holds", "tawm-authors-code-bc"),
             ("dynamics", "dynamics: the authors' flags in our recipe", "tawm-euler-authors-dynamics", "tawm-euler"),
             ("recipe and dynamics", "recipe and dynamics: ours against the authors'", "tawm-euler",
              "tawm-authors-code-our-planner")),
)

PROFILES = {p.name: p for p in (SMOKE, DEFAULT, PAPER, PAPER_REGIME)}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise UserError(f"unknown profile {name!r}: use one of {', '.join(PROFILES)}")
    return PROFILES[name]
