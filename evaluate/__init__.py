"""Evaluations of world models across control rates: prediction_error, spectral, closed_loop, and
the common pieces they share, one subpackage (and one command) each."""
