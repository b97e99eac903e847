"""Typed configuration of the TD-MPC2-style world model and its learner (parsed by tyro).

Defaults are TD-MPC2's (Hansen et al., 2024) unless a field says otherwise (docs/decisions.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Literal

from tawm_data.common.units import Seconds, SecondsList
from tawm_models.mts3.config import Mts3Config

PRESETS: dict[int, dict[str, int]] = {
    # TD-MPC2's MODEL_SIZE table; preset 1 has 2 Q heads, the others TD-MPC2's 5.
    1: {"enc_dim": 256, "mlp_dim": 384, "latent_dim": 128, "num_enc_layers": 2, "num_q": 2},
    5: {"enc_dim": 256, "mlp_dim": 512, "latent_dim": 512, "num_enc_layers": 2, "num_q": 5},
    19: {"enc_dim": 1024, "mlp_dim": 1024, "latent_dim": 768, "num_enc_layers": 3, "num_q": 5},
}


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of the world model (encoder, dynamics, reward, Q ensemble, policy prior)."""

    preset: Literal[1, 5, 19] = 1
    """TD-MPC2 size preset (millions of parameters): the widths below unless set."""
    enc_dim: int | None = None
    """Encoder hidden width (None: the preset's)."""
    mlp_dim: int | None = None
    """Hidden width of the dynamics, reward, Q and policy MLPs (None: the preset's)."""
    latent_dim: int | None = None
    """Latent size, a multiple of simnorm_dim (None: the preset's)."""
    num_enc_layers: int | None = None
    """Encoder layers including the output layer (None: the preset's)."""
    num_q: int | None = None
    """Q heads in the ensemble, at least 2 (None: the preset's)."""
    simnorm_dim: int = 8
    """SimNorm group size: the latent is simplices of this size."""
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
    """Time-aware integrator: euler (Eq. 2, the authors'), rk4 or rk4-paper (Eq. 4)."""
    tau: Literal["linear", "log10", "ln"] = "linear"
    """τ(Δt): linear = Δt / 50 ms (docs/design.md §6), log10 the authors', ln the text's."""
    dt_input: Literal["log", "raw"] = "log"
    """Δt input of d, reward, Q and policy: normalised log Δt or raw seconds (the authors')."""
    latent_norm: Literal["exp", "renorm", "authors"] = "exp"
    """Latent step: exp = SimNorm(log z + τ·d) (docs/decisions.md), authors z + τ·d, renorm."""

    reward_input: Literal["next-latent", "latent-action"] = "next-latent"
    """Reward head input: next-latent R(z') (Dreamer's; docs/decisions.md) or latent-action R(z, a)."""

    dt_unit: Literal["period", "paper"] = "period"
    """Δt of τ and the Δt input: the control period (docs/design.md §1), or paper = period / 10."""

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
    """Weight of the latent consistency loss (TD-MPC2: 20; 1000 offline, docs/decisions.md)."""
    consistency_dt_power: float = 1.0
    """Consistency error weight (1/Δt)^p, batch mean 1; 0: TD-MPC2 (docs/decisions.md)."""
    reward_coef: float = 0.1
    """Weight of the reward cross-entropy."""
    frame_coef: float = 1.0
    """Weight of a linear frame decoder's loss, beyond TD-MPC2 (0: off; docs/decisions.md)."""
    value_coef: float = 0.1
    """Weight of the TD value cross-entropy."""
    discount: float = 0.95
    """TD discount per Δt_ref (discount-per second) or per step."""
    discount_per: Literal["second", "step"] = "second"
    """second: discount^(Δt/Δt_ref), a horizon in seconds (docs/decisions.md); step: TD-MPC2's."""
    reward: Literal["end", "integrated"] = "end"
    """Training reward: end = the window's end reward (docs/design.md §3), integrated = ∫ r dt / Δt_ref."""
    dt_ref: Seconds = 0.025
    """Δt_ref of discount-per second and reward integrated (s; the fixed baseline's step)."""
    entropy_coef: float = 1e-4
    """Entropy bonus of the policy prior's loss."""
    entropy: Literal["scaled", "authors", "plain"] = "scaled"
    """Entropy term (tawm_models.entropy): scaled = TD-MPC2's, authors = the TAWM code's, plain = −log π."""
    polyak: float = 0.01
    """Polyak rate of the target Q (TD-MPC2's tau) and of the Q scale's running estimate."""
    lr: float = 3e-4
    """Adam learning rate."""
    enc_lr_scale: float = 0.3
    """Encoder learning rate = lr × this."""
    grad_clip_norm: float = 20.0
    """Gradient-norm clip of the world-model and policy updates."""
    bc_coef: float = 100.0
    """Weight of a TD3+BC behaviour-cloning term on the prior (0: off; docs/decisions.md)."""
    pi_ema: float = 0.0
    """Polyak rate of an EMA of the prior's weights, which evaluations use (0: off)."""
    value_target: Literal["policy", "dataset"] = "policy"
    """TD target's next action: policy (a prior sample) or dataset (a_{t+1}; needs horizon >= 2)."""
    expectile: float = 0.5
    """Expectile τ of the value loss (IQL); 0.5: the plain loss."""


def from_dict(cls, data: dict):
    """Rebuild a (nested-free) config dataclass from a stored dict, ignoring unknown keys."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in data.items() if k in names})


@dataclass(frozen=True)
class DtConfig:
    """Which control periods Δt the training sequences have (docs/design.md §1)."""

    sampler: Literal["loguniform", "uniform", "choice", "curriculum"] = "loguniform"
    """Time-aware Δt distribution: loguniform or uniform on [low, high], choice, or curriculum."""
    low: Seconds = 0.001
    """Lower end of the Δt range."""
    high: Seconds = 0.05
    """Upper end of the Δt range."""
    choices: SecondsList = field(default_factory=lambda: [0.0025, 0.0125, 0.025])
    """Δt values of --dt.sampler choice."""
    per: Literal["sample", "episode", "period"] = "sample"
    """One Δt per training sample, one per episode (Algorithm 1), or each episode's own recorded control period."""
    curriculum_updates: list[int] = field(default_factory=lambda: [100_000, 200_000])
    """Updates at which the curriculum's upper end moves on (the authors': 100k, 200k)."""
    curriculum_high: SecondsList = field(default_factory=lambda: [0.02, 0.03])
    """The curriculum's upper ends before each of curriculum-updates (the authors': 20, 30 ms)."""
    fixed: Seconds = 0.025
    """The one Δt of a fixed-Δt model (25 ms: TD-MPC2's Meta-World step; docs/design.md §1)."""


@dataclass(frozen=True)
class TrainConfig:
    """Train a world model offline from a tawm store (``python -m tawm_models.train``)."""

    config: Literal["default", "tdmpc2", "authors", "paper"] = "default"
    """A named set of options (tawm_models.presets); contradicting options are refused."""
    model: str = "tawm"
    """Learner kind: tawm (time-aware), fixed (fixed-Δt) or mts3; see registry.LEARNERS."""
    task: str = "lever-pull-v3"
    """Meta-World task; its store is data/<task>.zarr unless --store is given."""
    store: Path | None = None
    """The tawm store to train on (default: data/<task>.zarr)."""
    out: Path | None = None
    """Run folder (default: runs/<model>-<task>-seed<seed>)."""
    updates: int = 2000
    """Total updates of the run (with --resume: the total to reach)."""
    batch_size: int = 256
    """Sequences per update."""
    seed: int = 0
    """Seed of initialisation, sampling and dropout."""
    split_seed: int = 0
    """Seed of the train/val/test episode split."""
    split_fractions: tuple[float, float, float] = (0.75, 0.05, 0.2)
    """Train/validation/test fractions of each behaviour kind's episodes."""
    min_val_episodes: int = 5
    """Refuse a split with fewer validation episodes."""
    every_kind: bool = True
    """Refuse a split that leaves a behaviour kind out of train, validation or test."""
    train_episodes: int | None = None
    """Train on only this many training episodes, stratified (None: all)."""
    select_by: str = "auto"
    """Validation metric (lower is better) picking checkpoints/best.pt; auto: the learner's."""
    log_every: int = 25
    """Log the mean training losses to metrics.csv every N updates."""
    checkpoint_every: int = 500
    """Checkpoint and validate every N updates (and at the end)."""
    val_batches: int = 4
    """Validation batches per checkpoint, drawn once."""
    device: str = "auto"
    """auto (CUDA when present, else CPU), cpu, cuda or cuda:N."""
    threads: int = 0
    """CPU threads for torch (0: torch's default)."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint (--updates may grow)."""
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
    """MTS3's options (--model mts3 only, which ignores --arch and --learner)."""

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
"""ModelConfig fields added later, with the value older checkpoints' models have."""


def arch_from_dict(data: dict) -> ModelConfig:
    """The ModelConfig of a stored dict, missing fields read as ARCH_LEGACY."""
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
