"""Typed configuration of the TD-MPC2-style world model and its learner (parsed by tyro).

Defaults are TD-MPC2's (Hansen et al., 2024) and the time-aware options' defaults are argued in
their docstrings. A config is stored in every checkpoint as a plain dict (:func:`to_dict`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Literal

from tawm_data.common.units import Seconds, SecondsList
from tawm_models.mts3.config import Mts3Config

PRESETS: dict[int, dict[str, int]] = {
    # TD-MPC2's MODEL_SIZE table; preset 1 has 2 Q heads (1.21 M parameters with Meta-World's
    # 39-D observations), the others TD-MPC2's default of 5.
    1: {"enc_dim": 256, "mlp_dim": 384, "latent_dim": 128, "num_enc_layers": 2, "num_q": 2},
    5: {"enc_dim": 256, "mlp_dim": 512, "latent_dim": 512, "num_enc_layers": 2, "num_q": 5},
    19: {"enc_dim": 1024, "mlp_dim": 1024, "latent_dim": 768, "num_enc_layers": 3, "num_q": 5},
}


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of the world model (encoder, dynamics, reward, Q ensemble, policy prior)."""

    preset: Literal[1, 5, 19] = 1
    """TD-MPC2 size preset in millions of parameters: sets the widths below unless overridden."""
    enc_dim: int | None = None
    """Encoder hidden width (None: the preset's)."""
    mlp_dim: int | None = None
    """Hidden width of dynamics, reward, Q and policy MLPs (None: the preset's)."""
    latent_dim: int | None = None
    """Latent size, a multiple of simnorm_dim (None: the preset's)."""
    num_enc_layers: int | None = None
    """Encoder layers including the output layer (None: the preset's)."""
    num_q: int | None = None
    """Q heads in the ensemble, at least 2 (None: the preset's)."""
    simnorm_dim: int = 8
    """SimNorm group size: the latent is a concatenation of simplices of this size."""
    num_bins: int = 101
    """Two-hot bins of the reward and Q heads (symlog space)."""
    vmin: float = -10.0
    """Lowest two-hot bin (symlog space)."""
    vmax: float = 10.0
    """Highest two-hot bin (symlog space)."""
    dropout: float = 0.01
    """Dropout after the first layer of each Q head."""
    log_std_min: float = -10.0
    """Lower bound of the policy's log standard deviation."""
    log_std_max: float = 2.0
    """Upper bound of the policy's log standard deviation."""
    integrator: Literal["euler", "rk4", "rk4-paper"] = "euler"
    """Time-aware dynamics integrator (tawm_models.time): euler is Eq. 2 with τ, the authors'
    config default and their best logs; rk4 the textbook method; rk4-paper Eq. 4 as written."""
    tau: Literal["linear", "log10", "ln"] = "linear"
    """τ(Δt): linear = Δt / 50 ms (default, beyond the paper: the ODE's step, moving z in
    proportion to the time it covers; docs/design.md §6); log10 = (log10 Δt + 5)·[Δt > 0] as the
    authors' code (exact z' = z at Δt = 0, positive on the whole range); ln = max(0, ln Δt + 5)
    as the text, frozen below 6.7 ms."""
    dt_input: Literal["log", "raw"] = "log"
    """Δt feature given to d, reward, Q and policy: normalised log Δt (default: on the scale of
    the other inputs) or raw seconds (the authors' code)."""
    latent_norm: Literal["exp", "renorm", "authors"] = "exp"
    """How an integrated step moves z along d. exp (default, beyond the paper): d's raw output is
    a log-rate and z' = SimNorm(log z + τ·d), z'_i ∝ z_i·exp(τ·d_i): on the simplex, exactly z at
    τ = 0, and near z for small τ whatever d outputs (at init d ≈ 0: the model starts as a latent
    hold). authors and renorm SimNorm d's output: authors z' = z + τ·d as their code, so each
    group of z' sums to 1 + τ, off the simplex the encoder targets live on (the consistency loss
    has a floor); renorm z' = (z + τ·d)/(1 + τ), on the simplex, exactly z at Δt = 0."""

    reward_input: Literal["next-latent", "latent-action"] = "next-latent"
    """What the reward head reads. latent-action: R(z, a) as TD-MPC2 and the authors; next-latent
    (default, beyond both; Dreamer's choice): R(z') of the latent the step ends in, the state the
    store's end-of-window reward is a function of (docs/design.md §3), so an action earns reward
    only through where the dynamics take it. Trained offline, R(z, a) extrapolates in a: MPPI
    found action sequences it scored 2.5× the data's (issue 13)."""

    dt_unit: Literal["period", "paper"] = "period"
    """The Δt that τ and the Δt input are computed from: period = the control period (default,
    docs/design.md §1); paper = the paper's Δt, control period / 10, as the authors' code computes
    both from MuJoCo's timestep (an agent step is 10 of them). Δt is given in control periods
    either way."""

    def resolved(self) -> ModelConfig:
        """This config with every None width filled from the preset."""
        base = PRESETS[self.preset]
        return replace(self, **{k: v if getattr(self, k) is None else getattr(self, k) for k, v in base.items()})


@dataclass(frozen=True)
class LearnerConfig:
    """TD-MPC2's losses and optimisation (one update = one batch of sequences)."""

    horizon: int = 3
    """Latent rollout length H of each training sequence."""
    rho: float = 0.5
    """Temporal weight: the loss at rollout step t is weighted by rho**t."""
    consistency_coef: float = 1000.0
    """Weight of the latent consistency loss. 1000 (default, beyond the paper); TD-MPC2 and the
    authors use 20 (set by --config tdmpc2, authors, paper). Offline at 1-50 ms a step moves the
    latent little, so the consistency error is ~1e-5-1e-4 while the reward and value
    cross-entropies are ~0.3-0.5: at 20 the dynamics are trained mostly by the reward loss and the
    time-aware model lost to "nothing changes" 0.25 s ahead at every Δt on handle-pull and
    sweep-into. Issue 13, lever-pull, seed 0, 2 000 updates, frame error 0.25 s ahead at
    1/10/25/50 ms on the test episodes: 0.91/0.48/0.43/0.37 at 20, 0.34/0.32/0.29/0.28 at 1000
    (with --learner.consistency-dt-power 1), hold 0.36/0.39/0.30/0.36."""
    consistency_dt_power: float = 1.0
    """Time-aware models: each sample's consistency error is weighted by (1/Δt)^p, the weights
    normalised to mean 1 over the batch; 0: every sample alike (TD-MPC2, the authors). A rollout
    over a fixed span of time takes span/Δt steps, so its drift grows like the per-step error ×
    span/Δt (bias) or × sqrt(span/Δt) (noise): p = 1 (default, beyond the paper) weights the error
    per unit of time, p = 2 the error of the latent's rate of change. With p = 0 a 1 ms sample's
    squared error is ~1/2500 of a 50 ms one's. Issue 13 (seed 0, consistency-coef 1000, 2 000
    updates, frame error 0.25 s ahead at 1/10/25/50 ms): lever-pull 0.38/0.31/0.30/0.27 at p = 0,
    0.34/0.32/0.29/0.28 at 1, 0.53/0.53/0.65/0.55 at 2; sweep-into 0.61/0.59/0.59/0.58 at 0
    (its held-out loss picked update 500), 0.48/0.42/0.41/0.41 at 1; handle-pull 0.83/0.54/0.50/0.55
    at 0 (update 500), 0.74/0.61/0.58/0.59 at 1. Fixed-Δt models ignore it (one Δt per batch)."""
    reward_coef: float = 0.1
    """Weight of the reward cross-entropy."""
    frame_coef: float = 1.0
    """Weight of an auxiliary frame loss (beyond TD-MPC2, which has no decoder; 0 turns it off, as
    --config tdmpc2, authors and paper do): a linear decoder from the latent to the observed frame
    (the observation's first 18 values), applied to the encoded start and every rolled-out latent,
    squared error per dimension in units of the training batches' std, weighted by rho**t. It asks
    the latent and its dynamics to carry the frame itself, not only what reward and value need.
    Issue 13, chosen on validation episodes and validation seed 1 (seed-0 models, 2 000 updates,
    the study's stores; weight 0 / 0.1 / 1). Frame error 0.25 s ahead at 1/5/10/20/30/50 ms:
    handle-pull 0.67/0.58/0.61/0.62/0.52/0.79, 0.61/0.45/0.42/0.36/0.34/0.41,
    0.61/0.40/0.36/0.32/0.27/0.37 (hold 0.57/0.55/0.54/0.64/0.47/0.62); lever-pull and sweep-into
    within ±0.05 of each other at every weight. MPPI success (10/25/50 ms, 20 episodes each, the
    checkpoint select chose): handle-pull 0.25 / 0.27 / 0.47, lever-pull 1.0 / 0.90 / 1.0,
    sweep-into 0.85 / 0.82 / 0.82 (means 0.70 / 0.66 / 0.76); the prior's (10-50 ms) 0.69 / 0.67 /
    0.78. One-step latent skill against latent hold, every validation transition at 1/5/10/20/30/50
    ms: positive at every weight and Δt (at 1: handle-pull 0.35-0.69, lever-pull 0.05-0.62,
    sweep-into 0.08-0.36; at 0.1 0.57-0.73, 0.05-0.65, 0.20-0.35). From 256 sampled transitions it
    had looked negative at 1 (heavy tails: lever-pull's test split gives -0.52 / +0.24 / +0.15 at
    5 ms from 256 / 2 048 / every transition)."""
    value_coef: float = 0.1
    """Weight of the TD value cross-entropy."""
    discount: float = 0.95
    """Discount of the TD target per Δt_ref (--learner.discount-per second) or per step
    (TD-MPC2's heuristic for Meta-World's 100-step episodes of 25 ms)."""
    discount_per: Literal["second", "step"] = "second"
    """second (default, beyond the paper): discount^(Δt/Δt_ref) per step, one discount per second
    at every Δt, so Q's horizon in seconds (0.5 s at 0.95 and 25 ms) does not shrink 50× across
    the training mixture: per step, a 10 ms Q sees 0.2 s ahead, and on lever-pull the policy
    prior succeeded in 0.50 of episodes at 10-30 ms against 0.81 per second (issue 13). step:
    --learner.discount per step whatever its Δt (TD-MPC2 and the authors; set by --config
    tdmpc2, authors, paper)."""
    reward: Literal["end", "integrated"] = "end"
    """Reward a transition is trained on. end (default): the reward at the window's end
    (docs/design.md §3), as the authors' code, whose reward is Meta-World's instantaneous one
    at the step's end (their wrapper sums two env.step rewards, the last piece's); integrated
    (beyond the paper): ∫ r dt over the held window in units of Δt_ref (the store's per-row
    rewards × h / Δt_ref), so a 1 ms step earns 1/50 of a 50 ms one."""
    dt_ref: Seconds = 0.025
    """Δt_ref of discount-per second and reward integrated (default 25 ms, the fixed baseline's
    step: there both equal their per-step forms, the reward up to its mean over the window, so
    the fixed-Δt baseline trains the same either way)."""
    entropy_coef: float = 1e-4
    """Entropy bonus of the policy prior's loss."""
    entropy: Literal["scaled", "authors", "plain"] = "scaled"
    """The entropy term it weights (tawm_models.entropy): scaled = TD-MPC2's scaled_entropy
    (default, the reference the learner follows), authors = the TAWM code's action-dim-scaled
    Gaussian log-prob, plain = the unscaled −log π (4–5× weaker with A = 4)."""
    polyak: float = 0.01
    """Polyak rate of the target Q network (TD-MPC2's tau) and of the Q-scale's running estimate."""
    lr: float = 3e-4
    """Adam learning rate."""
    enc_lr_scale: float = 0.3
    """Encoder learning rate = lr × this."""
    grad_clip_norm: float = 20.0
    """Gradient-norm clip of the world-model and policy updates."""
    bc_coef: float = 100.0
    """Offline: weight of a behaviour-cloning term on the policy prior (TD3+BC, Fujimoto & Gu
    2021): bc_coef × the mean squared distance between the prior's mean action and the dataset's
    action at the same rolled-out latent, added to TD-MPC2's policy loss (whose Q is scaled to
    O(1) by its running 5-95 % range). Without it the prior maximises Q at actions the data never
    holds and turns bang-bang (issue 13). 100 (default) makes the prior a behaviour cloner with a
    small Q tilt and leaves improvement to MPPI: on handle-pull's aligned store (validation seed,
    checkpoints 1 500-3 000) its success averaged 0.76 against 0.33 at 2.5, and 0.62 against
    0.12 at the selected checkpoint; TD3+BC's own α = 2.5 is bc_coef 0.4 here. 0: TD-MPC2's
    online objective."""
    pi_ema: float = 0.0
    """Polyak rate of an exponential moving average of the policy prior's weights (Polyak &
    Juditsky 1992, as TD-MPC2 averages its target Q); 0 = off. When on, checkpoints hold the
    average as the prior every evaluation uses (its actions and MPPI's π-trajectories), the online
    weights beside it for resuming. Offline, the online prior's closed-loop success swings between
    checkpoints 500 updates apart (handle-pull, time-aware seed 1, validation seed: 0.76 at 2 500,
    0.09 at 3 000; issue 13)."""
    value_target: Literal["policy", "dataset"] = "policy"
    """TD target's next action: policy (TD-MPC2: a sample of the prior) or dataset (in-sample,
    SARSA/IQL-style: the data's next action a_{t+1}, so Q is only queried where the data has
    support; the last step of each sequence then has no value target; needs horizon >= 2)."""
    expectile: float = 0.5
    """Expectile τ of the value loss (IQL, Kostrikov et al. 2022): each head's cross-entropy is
    weighted 2·|τ - 1(target < Q)|. 0.5 is the plain loss; τ > 0.5 with value_target dataset
    fits an upper expectile of the in-sample targets (a conservative stand-in for max over a)."""


def from_dict(cls, data: dict):
    """Rebuild a (nested-free) config dataclass from a stored dict, ignoring unknown keys."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in data.items() if k in names})


@dataclass(frozen=True)
class DtConfig:
    """Which control periods Δt the training sequences have (docs/design.md §1; seconds in code,
    a unit on the command line). A time-aware model uses the mixture; a fixed-Δt model ``fixed``."""

    sampler: Literal["loguniform", "uniform", "choice", "curriculum"] = "loguniform"
    """Time-aware Δt distribution: loguniform or uniform on [low, high] (paper §4.2, App. B),
    choice of --dt.choices, or curriculum (the authors' code: loguniform with its upper end
    raised at --dt.curriculum-updates)."""
    low: Seconds = 0.001
    """Lower end of the Δt range."""
    high: Seconds = 0.05
    """Upper end of the Δt range."""
    choices: SecondsList = field(default_factory=lambda: [0.0025, 0.0125, 0.025])
    """Δt values of --dt.sampler choice."""
    per: Literal["sample", "episode"] = "sample"
    """One Δt per training sample, or one per episode (as Algorithm 1 draws one per episode)."""
    curriculum_updates: list[int] = field(default_factory=lambda: [100_000, 200_000])
    """Updates at which the curriculum's upper end moves to the next --dt.curriculum-high value
    and finally to --dt.high (the authors' code: 100k and 200k steps)."""
    curriculum_high: SecondsList = field(default_factory=lambda: [0.02, 0.03])
    """The curriculum's upper ends before each of --dt.curriculum-updates (authors: 20, 30 ms)."""
    fixed: Seconds = 0.025
    """The one Δt of a fixed-Δt model (default: 25 ms, the agent step of TD-MPC2 on Meta-World,
    two 12.5 ms env.steps, and of the paper's baseline at its Δt = 2.5 ms; docs/design.md §1)."""


@dataclass(frozen=True)
class TrainConfig:
    """Train a world model offline from a tawm store (``python -m tawm_models.train``)."""

    config: Literal["default", "tdmpc2", "authors", "paper"] = "default"
    """A named configuration setting several options at once (tawm_models.presets, README):
    tdmpc2 = the fixed-Δt baseline as TD-MPC2 trains it, authors = edm-wang/TAWM as run,
    paper = authors with the paper's RK4; an option contradicting it is refused."""
    model: str = "tawm"
    """Learner kind: tawm (time-aware TD-MPC2), fixed (fixed-Δt TD-MPC2) or mts3 (MTS3 at --dt.fixed);
    see registry.LEARNERS."""
    task: str = "lever-pull-v3"
    """Meta-World task whose default store data/<task>.zarr is used when --store is not given."""
    store: Path | None = None
    """The tawm store to train on (default: data/<task>.zarr, recorded by python -m tawm_data.collect)."""
    out: Path | None = None
    """Run folder for metrics.csv, config.json and checkpoints/ (default: runs/<model>-<task>-seed<seed>)."""
    updates: int = 2000
    """Total updates of the run (with --resume: the total to reach)."""
    batch_size: int = 256
    """Sequences per update."""
    seed: int = 0
    """Seed of initialisation, sampling and dropout: same seed and threads, same bytes (CPU)."""
    split_seed: int = 0
    """Seed of the train/val/test episode split."""
    split_fractions: tuple[float, float, float] = (0.75, 0.05, 0.2)
    """Train/validation/test fractions of each behaviour kind's episodes (the split is stratified
    by behaviour). On the default dataset (100 episodes per task) this is 74/6/20: a test split
    of 20 episodes with every kind, and enough validation episodes to select checkpoints on."""
    min_val_episodes: int = 5
    """Refuse a split whose validation set has fewer episodes: checkpoints are selected on it, and
    on 1-2 episodes that selection is noise."""
    every_kind: bool = True
    """Refuse a split that leaves a behaviour kind (random, medium, expert) out of train,
    validation or test."""
    train_episodes: int | None = None
    """Train on only this many episodes of the training split, for learning curves over dataset
    size with the same validation and test episodes: each kind's share (largest remainders) taken
    from the front of one seeded order per kind, so larger counts extend smaller ones up to that
    rounding. None: the whole training split."""
    select_by: str = "auto"
    """Validation metric (lower is better) whose best checkpoint is saved as checkpoints/best.pt,
    the one ``load_checkpoint(run_folder)`` and the evaluations load. auto: the learner's
    ``selection_metric`` (TD-MPC2: model_loss, its consistency, reward and frame terms on held-out
    episodes; MTS3: nll_open_loop, the held-out multi-step NLL)."""
    log_every: int = 25
    """Write the mean training losses of the last N updates to metrics.csv every N updates."""
    checkpoint_every: int = 500
    """Save a checkpoint and compute validation losses every N updates (and at the end)."""
    val_batches: int = 4
    """Batches of held-out (validation) episodes evaluated at each checkpoint; drawn once, so
    every checkpoint is scored on the same sequences."""
    device: str = "auto"
    """auto (CUDA when present, else CPU), cpu, cuda or cuda:N."""
    threads: int = 0
    """CPU threads for torch (0: torch's default). On a busy machine 1 can be much faster."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint (same arguments; --updates may grow)."""
    overwrite: bool = False
    """Replace an existing run folder."""
    progress: bool = True
    """Show a tqdm progress bar."""
    dt: DtConfig = field(default_factory=DtConfig)
    """Training Δt."""
    arch: ModelConfig = field(default_factory=ModelConfig)
    """World-model architecture."""
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    """Losses and optimisation."""
    mts3: Mts3Config = field(default_factory=Mts3Config)
    """MTS3's model and training options (--model mts3 only, which ignores --arch and --learner):
    sequences of window x sequence-windows steps at --dt.fixed; seeded by --seed + --mts3.seed."""

    def store_path(self) -> Path:
        return self.store if self.store is not None else Path("data") / f"{self.task}.zarr"

    def out_path(self) -> Path:
        return self.out if self.out is not None else Path("runs") / f"{self.model}-{self.task}-seed{self.seed}"


RUNTIME_KEYS = ("updates", "resume", "overwrite", "device", "threads", "progress")
"""TrainConfig fields that may change when a run is resumed (they do not change its results)."""


def config_dict(cfg) -> dict:
    """A JSON-ready dict of a (nested) config: Paths as strings."""
    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return str(v) if isinstance(v, Path) else v
    return clean(asdict(cfg))


ARCH_LEGACY = {"reward_input": "latent-action", "tau": "log10", "latent_norm": "renorm"}
"""ModelConfig fields added after checkpoints were written, with the value such a checkpoint's
model has (its stored config lacks the key; the new default would build another network)."""


def arch_from_dict(data: dict) -> ModelConfig:
    """The ModelConfig of a stored dict, reading a missing field as the model that had none."""
    return from_dict(ModelConfig, {**ARCH_LEGACY, **data})


def train_config_from_dict(data: dict) -> TrainConfig:
    """Rebuild a TrainConfig stored by :func:`config_dict`."""
    top = {k: v for k, v in data.items() if k not in ("dt", "arch", "learner", "mts3")}
    for key in ("store", "out"):
        if top.get(key) is not None:
            top[key] = Path(top[key])
    if "split_fractions" in top:
        top["split_fractions"] = tuple(top["split_fractions"])
    return TrainConfig(**top, dt=from_dict(DtConfig, data["dt"]), arch=arch_from_dict(data["arch"]),
                       learner=from_dict(LearnerConfig, data["learner"]),
                       mts3=from_dict(Mts3Config, {k: tuple(v) if isinstance(v, list) else v
                                                   for k, v in data.get("mts3", {}).items()}))
