"""``python -m evaluate.spectral``: spectra, f_max, Δt_max and aliasing of high-rate stores."""
