"""Acting with a trained checkpoint's policy prior, e.g. to record a half-trained agent's data.

:class:`CheckpointPolicy` has the recorder's policy interface (``needs_obs``,
``act(obs, hold_dt)``, see tawm_data.recording.policies) so ``--policy checkpoint:PATH`` can construct it.
Wiring that option into the recorder is tawm_data's change (not made here). MPPI planning over
the model is issue 8's planner, not this class.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from tawm_models.checkpoint import load_world_model


class CheckpointPolicy:
    """The policy prior p(z, Δt) of a checkpoint: its mean action (``sample=False``) or a seeded
    sample. A time-aware model is given the hold's duration as Δt; a fixed-Δt model acts as
    trained whatever the hold (it cannot take another Δt).

    The observation should be docs/design.md §3's at the control period the model acts at (previous
    frame one period earlier); the recorder's scripted policies get the frame 12.5 ms earlier.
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
