"""Exact resampling of a store to any Δt: datasets, samplers, chains."""
