"""``python -m evaluate.closed_loop``: closed-loop control success across control periods Δt."""
