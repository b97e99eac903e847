"""``python -m evaluate.prediction_error``: multi-Δt open-loop prediction error on test episodes."""
