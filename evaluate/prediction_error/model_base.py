"""What every model predictor of ``evaluate.prediction_error`` shares, whatever the model's kind:
its name, split and training Δt from the loaded checkpoint, and its modes at a Δt with the note
the table prints beside them."""

from __future__ import annotations

from pathlib import Path

from tawm_models.loaded import LoadedModel, Mode, Period


def model_name(path: Path) -> str:
    """A checkpoint's name in the table: its run folder's."""
    return path.parent.parent.name if path.suffix == ".pt" else path.name


def mode_note(model: LoadedModel, mode: Mode, period: Period) -> str:
    """The table's note on ``model`` scored in ``mode`` at ``period``."""
    if model.train_dt is None:
        return ""
    parts = [f"train_dt_ms={model.train_dt * 1000:g}"]
    if model.context_steps(period) > 1:
        parts.append(f"context {model.context_steps(period)} steps")
    if mode.name == "adjusted":
        parts.append(f"applied {mode.applications}x")
    flag = "" if mode.exact else f"; Δt/Δt_train = {period.seconds / model.train_dt:.3g} not a whole number"
    return "; ".join(parts) + flag


class ModelPredictor:
    """A :class:`~tawm_models.loaded.LoadedModel` as a predictor; ``mode`` is set before each rollout."""

    def __init__(self, path: Path, model: LoadedModel) -> None:
        self.model, self.name, self.kind = model, model_name(Path(path)), model.kind
        self.train_dt, self.device = model.train_dt, model.device
        self.test_episodes, self.val_episodes = list(model.split.test), list(model.split.val)
        self.mode, self.store_note = Mode(), ""

    def modes(self, period: Period) -> list[tuple[Mode, str]]:
        """(mode, note) of every mode the model is scored in at ``period``."""
        return [(mode, mode_note(self.model, mode, period)) for mode in self.model.modes(period)]
