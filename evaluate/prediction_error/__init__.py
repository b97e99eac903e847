"""``python -m evaluate.prediction_error``: multi-Δt open-loop prediction error on test episodes.

- :mod:`.cli` — the configuration, the scoring loop and the outputs (table, figures, summary).
- :mod:`.references` — reference predictors (hold, constant velocity, per-Δt linear).
- :mod:`.models` — TD-MPC2-style checkpoints as predictors (readout, direct/adjusted modes).
- :mod:`.decoding` — models that predict observations themselves (MTS3) as predictors.
- :mod:`.plots`, :mod:`.summary` — figures and the markdown summary of the tidy table.
"""
