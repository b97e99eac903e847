"""Acting with a trained checkpoint's policy prior, e.g. to record a half-trained agent's data.

:class:`CheckpointPolicy` has the recorder's policy interface (tawm_data.recording.policies), so
``--policy checkpoint:PATH`` can construct it; MPPI planning is :mod:`tawm_models.planner`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from tawm_models.checkpoint import load_world_model


class CheckpointPolicy:
    """The policy prior of a checkpoint: its mean action, or a seeded sample (``sample=True``).

    A time-aware model gets the hold's duration as Δt; the observation should be docs/design.md §3's
    at the control period the model acts at.
    """

    needs_obs = True

    def __init__(self, path: str | Path, device: str = "cpu", sample: bool = False, seed: int = 0) -> None:
        self.model, self.info = load_world_model(path, device=device)
        self.name = Path(path).stem
        self.sample = sample
        self.device = next(self.model.parameters()).device
        self.generator = torch.Generator(device=self.device).manual_seed(seed)

    @torch.no_grad()
    def act(self, obs: np.ndarray, hold_dt: float) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device).reshape(1, -1)
        z = self.model.encode(o)
        dt = torch.tensor([hold_dt], dtype=torch.float32, device=self.device) if self.model.time_aware else None
        action, info = self.model.pi(z, dt, generator=self.generator)
        return (action if self.sample else info["mu"])[0].double().cpu().numpy()
