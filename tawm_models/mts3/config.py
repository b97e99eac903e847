"""Hyper-parameters of MTS3 (defaults: the authors' ``default_mts3.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Mts3Config:
    """MTS3 model and training options at one fixed Δt."""

    window: int = 15
    """H: fast steps per slow (task) step (authors: 15)."""

    sequence_windows: int = 24
    """Windows per training sequence (authors: 24); evaluation uses the first 2 as context."""

    latent_obs_dim: int = 30
    """m: latent observation width; the latent states are 2·m wide (authors: 30)."""

    obs_encoder_hidden: tuple[int, ...] = (120,)
    """Hidden widths of the worker's observation encoder (authors: [120])."""

    abstract_encoder_hidden: tuple[int, ...] = (240,)
    """Hidden widths of the abstract observation and action encoders (authors: [240])."""

    decoder_hidden: tuple[int, ...] = (240,)
    """Hidden widths of the decoder's mean and variance networks (authors: [240])."""

    control_hidden: tuple[int, ...] = (120,)
    """Hidden widths of the worker's control network b(a) (authors: [120])."""

    bandwidth: int = -1
    """Band half-width of A's and X's blocks (RKN); negative: full blocks."""

    transition_identity: bool = False
    """Add I to A's and X's diagonal blocks (RKN; docs/mts3.md)."""

    encoder_out_norm: bool = False
    """LayerNorm on the encoders' latent means (the authors' 'post')."""

    initial_state_covar: float = 10.0
    """Initial variance of the latent states (authors: 10)."""

    initial_side_covar: float = 1.0
    """Initial cross covariance σs (authors: 1; must be < initial_state_covar)."""

    process_noise: float = 0.1
    """Initial process noise variance, learned per dimension (authors: 0.1)."""

    lr: float = 3e-3
    """Adam learning rate (authors: 3e-3)."""

    grad_clip: float = 5.0
    """Clip of the gradients' global norm (authors: 5); 0 disables."""

    obs_mask_rate: float = 0.15
    """Fraction of single observations hidden in training (authors' hard-coded 0.15)."""

    window_mask_max: float = 0.75
    """Top of the window-mask rate curriculum, U(0, r) per update (authors: 0.75)."""

    window_mask_start: float = 0.05
    """r at the first update (the authors' task_imp: 0.05)."""

    window_mask_step: float = 0.1
    """r grows by this every window-mask-every updates (authors: 0.1)."""

    window_mask_every: int = 15
    """Updates between raises of r (0: no curriculum)."""

    detach_between_windows: bool = True
    """Stop gradients through the worker state at window boundaries (the authors')."""

    min_obs_std: float = 1e-6
    """Dimensions with a training std below this stay unscaled."""

    seed: int = 0
    """Seed of the parameter initialisation and of the training masks."""

    def __post_init__(self) -> None:
        if min(self.window, self.latent_obs_dim, self.sequence_windows) < 1:
            raise ValueError("window, latent_obs_dim and sequence_windows must be >= 1")
        if not (0.0 <= self.obs_mask_rate < 1.0 and 0.0 <= self.window_mask_start <= self.window_mask_max <= 1.0):
            raise ValueError("obs_mask_rate must lie in [0, 1) and 0 <= window_mask_start <= window_mask_max <= 1")
        if self.window_mask_step < 0 or self.window_mask_every < 0:
            raise ValueError("window_mask_step and window_mask_every must be >= 0")
        if not 0.0 <= abs(self.initial_side_covar) < self.initial_state_covar:
            raise ValueError("need |initial_side_covar| < initial_state_covar for a positive definite start")
        if self.process_noise <= 0 or self.lr <= 0:
            raise ValueError("process_noise and lr must be > 0")
