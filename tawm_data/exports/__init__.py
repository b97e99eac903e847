"""Exports of a store at one Δt: HDF5 round trip, D4RL, Minari, and their shapes."""
