"""Pieces every evaluation shares: metrics, tidy tables and provenance, figure saving."""
