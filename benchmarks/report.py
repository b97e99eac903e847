"""Lines the benchmark reports share."""

from __future__ import annotations

import contextlib
import time

import torch

import tawm_models.fused as fused
from tawm_models.flops import time_matmuls


def path_line(fused_run: dict | None, eager_run: dict | None) -> str:
    """Which LayerNorm+Mish path measured faster in this run, and whether the default is that one."""
    default = "fused" if fused.enabled() else "eager"
    how = fused.decided_by()
    if how == "measurement":
        made = fused.choice()
        how = (f"the machine was busy: the kernel, unmeasured, at {made['threads']} thread(s)" if made.get("busy") else
               f"measured fused {made['fused_ms']:.2f} vs eager {made['eager_ms']:.2f} ms at {made['threads']} thread(s)")
    if fused_run is None or eager_run is None:
        return f"default path: {default} ({how}); fused path not measured (no kernel here)"
    faster = "fused" if fused_run["ms"] < eager_run["ms"] else "eager"
    return (f"default path: {default} ({how}); here fused {fused_run['ms']:.1f} ms vs eager {eager_run['ms']:.1f} ms "
            f"(wall), {fused_run['cpu_ms']:.1f} vs {eager_run['cpu_ms']:.1f} ms (CPU): the {faster} path is faster, "
            f"{'the default' if faster == default else 'NOT the default'}")


@contextlib.contextmanager
def one_thread():
    """Run the block with one torch thread."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def one_thread_cpu(fn, records, n: int = 7) -> tuple[float, float]:
    """(CPU-time median of ``fn``, CPU time of its recorded matmuls), both at one torch thread.

    The ratio the benchmarks assert: one thread's CPU time barely moves when other jobs share the
    cores, where wall time and multi-threaded CPU time (OpenMP spin-waits) do.
    """
    with one_thread():
        fn()
        times = []
        for _ in range(n):
            start = time.process_time()
            fn()
            times.append(time.process_time() - start)
        bound = min(time_matmuls(records, timer=time.process_time) for _ in range(2))
    return sorted(times)[n // 2], bound


def torch_profile_table(fn, runs: int = 3, rows: int = 12) -> str:
    """Where ``fn``'s time goes: torch ops by self CPU time per call of ``fn`` (torch.profiler)."""
    from torch.profiler import ProfilerActivity, profile

    fn()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(runs):
            fn()
    events = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    total = sum(e.self_cpu_time_total for e in events)
    lines = [f"  {'op':40s} {'self ms/call':>12s} {'share':>6s} {'calls':>6s}"]
    for e in events[:rows]:
        lines.append(f"  {e.key[:40]:40s} {e.self_cpu_time_total / runs / 1e3:12.2f} "
                     f"{e.self_cpu_time_total / total:6.1%} {e.count // runs:6d}")
    return "\n".join(lines)


def python_profile_table(fn, rows: int = 12) -> str:
    """Where ``fn``'s time goes: Python functions by own time (cProfile), for the recorder."""
    import cProfile
    import io
    import pstats

    prof = cProfile.Profile()
    prof.runcall(fn)
    text = io.StringIO()
    pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(rows)
    body = text.getvalue()
    return body[body.index("ncalls"):].rstrip() if "ncalls" in body else body
