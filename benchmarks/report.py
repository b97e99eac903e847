"""Lines the benchmark reports share."""

from __future__ import annotations

import tawm_models.fused as fused


def path_line(fused_run: dict | None, eager_run: dict | None) -> str:
    """Which LayerNorm+Mish path measured faster in this run, and whether the default is that one."""
    default = "fused" if fused.enabled() else "eager"
    how = fused.decided_by()
    if how == "measurement":
        made = fused.choice()
        how = f"measured fused {made['fused_ms']:.2f} vs eager {made['eager_ms']:.2f} ms at {made['threads']} thread(s)"
    if fused_run is None or eager_run is None:
        return f"default path: {default} ({how}); fused path not measured (no kernel here)"
    faster = "fused" if fused_run["ms"] < eager_run["ms"] else "eager"
    return (f"default path: {default} ({how}); here fused {fused_run['ms']:.1f} ms vs eager {eager_run['ms']:.1f} ms "
            f"(wall), {fused_run['cpu_ms']:.1f} vs {eager_run['cpu_ms']:.1f} ms (CPU): the {faster} path is faster, "
            f"{'the default' if faster == default else 'NOT the default'}")
