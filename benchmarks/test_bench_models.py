"""World-model update speed: fixed-Δt vs time-aware Euler vs time-aware RK4 at TD-MPC2's
preset 1, batch 256, horizon 3, each against a matmul FLOP bound measured in the same run.

Run: .venv/bin/pytest benchmarks/test_bench_models.py -m benchmark --benchmark-enable -p no:cacheprovider -s

The bound: every matrix product one update executes (forward and backward) is recorded with its
shapes (tawm_models.flops), then each is replayed alone on fresh tensors in this process; their
summed time is what the update would take if everything but its matmuls were free. Besides
pytest-benchmark's wall times, the table gives CPU-time medians (``cpu`` columns): with one
thread they are what the update costs even while other jobs share the cores. Threads:
``$TAWM_BENCH_THREADS`` (default: torch's default). ``fixed``, ``tawm-euler`` and ``tawm-rk4`` take
the default path (``tawm_models.fused.enabled()``); ``fixed-fused`` and ``fixed-eager`` are the
fixed-Δt update with the fused LayerNorm+Mish kernel forced on and off, so the report says whether
the default is the faster path.
Goals: fixed ≤ 1.5× its bound at first, ≤ 2.0× now; time-aware/fixed ≤ 1.15 (Euler), ≤ 2.5 (RK4).
Asserted on one thread's CPU time (``benchmarks.report.one_thread_cpu``), with margins for a busy
2-core machine: each update ≤ MAX_X_BOUND × its bound, time-aware / fixed ≤ MAX_X_FIXED.

``test_stacking_bound`` asks whether stacked training (K models in one process) can pay
here: it times the same update at batch 1. What a batch-1 update costs (Python, dispatch, autograd
bookkeeping and matmuls too small to matter) is the most that stacking K models could share among
them; whatever grows with the batch each model still pays alone. So ``t(256) / (t(256) − t(1))``
bounds the models·updates/s that stacking gains over separate processes with perfect scaling, and
the bound is generous (batch 1 still does some real arithmetic).
"""

from __future__ import annotations

import contextlib
import time
from types import SimpleNamespace

import pytest
import torch

import tawm_models.fused as fused
from benchmarks.report import one_thread_cpu, path_line, torch_profile_table
from tawm_models.agent import TDMPC2Learner
from tawm_models.config import LearnerConfig, ModelConfig
from tawm_models.flops import record_matmuls, time_matmuls, total_macs

pytestmark = pytest.mark.benchmark
B, H = 256, 3
KINDS = {"fixed": (False, "euler"), "tawm-euler": (True, "euler"), "tawm-rk4": (True, "rk4"),
         "fixed-fused": (False, "euler"), "fixed-eager": (False, "euler")}
FORCED = {"fixed-fused": True, "fixed-eager": False}
RESULTS: dict[str, dict] = {}
# At 1 thread, idle, the default update measured 1.58-1.89x its bound, eager forced 2.18-2.55x
# (README, Benchmarks); beside the study (load ~8 on 2 cores, 2026-12-22) 1.47-1.64x, eager 2.12x.
MAX_X_BOUND = {"fixed": 3.0, "tawm-euler": 3.0, "tawm-rk4": 3.0, "fixed-fused": 3.0, "fixed-eager": 4.0}
# Goals 1.15 and 2.5 (measured beside the study: 0.93 and 1.32); the time-aware update does the
# fixed one's work plus a Δt input (RK4: four d calls).
MAX_X_FIXED = {"tawm-euler": 1.5, "tawm-rk4": 3.5}



def _setup(kind: str) -> tuple[TDMPC2Learner, SimpleNamespace]:
    time_aware, integrator = KINDS[kind]
    torch.manual_seed(0)
    learner = TDMPC2Learner(ModelConfig(preset=1, integrator=integrator), LearnerConfig(), 39, 4, time_aware, 0.0125)
    g = torch.Generator().manual_seed(0)
    dt = torch.exp(torch.empty(B).uniform_(-6.9, -3.0, generator=g)) if time_aware else torch.full((B,), 0.0125)
    batch = SimpleNamespace(obs=torch.randn(H + 1, B, 39, generator=g), action=torch.rand(H, B, 4, generator=g) * 2 - 1,
                            reward=torch.rand(H, B, generator=g) * 10, dt=dt)
    return learner, batch


def _cpu_seconds(fn, *args) -> float:
    start = time.process_time()
    fn(*args)
    return time.process_time() - start


@pytest.mark.parametrize("kind", list(KINDS))
def test_update_speed(benchmark, kind, threads):
    if kind in FORCED and not fused.available():
        pytest.skip("the fused kernel cannot be built here")
    with fused.use(FORCED[kind]) if kind in FORCED else contextlib.nullcontext():
        learner, batch = _setup(kind)
        for _ in range(2):
            learner.update(batch)
        records = record_matmuls(lambda: learner.update(batch))
        bound = time_matmuls(records)
        benchmark.pedantic(learner.update, args=(batch,), rounds=8, warmup_rounds=1, iterations=1)
        bound = min(bound, time_matmuls(records))  # best of before and after: the machine is shared
        cpu = sorted(_cpu_seconds(learner.update, batch) for _ in range(8))[4]
        bound_cpu = time_matmuls(records, timer=time.process_time)
        cpu1, bound1 = one_thread_cpu(lambda: learner.update(batch), records)
    median = benchmark.stats.stats.median
    RESULTS[kind] = {"ms": median * 1e3, "bound_ms": bound * 1e3, "cpu_ms": cpu * 1e3, "bound_cpu_ms": bound_cpu * 1e3,
                     "gflop": 2 * total_macs(records) / 1e9, "params": learner.model.total_params,
                     "cpu1_ms": cpu1 * 1e3, "bound1_ms": bound1 * 1e3}
    benchmark.extra_info.update(RESULTS[kind], threads=threads, ratio_to_bound=median / bound)
    assert cpu1 / bound1 <= MAX_X_BOUND[kind], f"{kind} update {cpu1 / bound1:.2f}x its bound (1 thread, CPU)"


def test_report(threads):
    """The table: updates/s, FLOP bound, and the ratios, from the runs above."""
    if "fixed" not in RESULTS:
        pytest.skip("run with the update benchmarks")
    fixed, fixed_cpu = RESULTS["fixed"]["ms"], RESULTS["fixed"]["cpu_ms"]
    lines = [f"\nworld-model update, preset 1 ({RESULTS['fixed']['params']:,} params), batch {B}, horizon {H}, "
             f"{threads} thread(s), fp32; wall (pytest-benchmark median) | CPU time (median)",
             f"{'kind':12s} {'ms/update':>9s} {'updates/s':>9s} {'GFLOP':>6s} {'bound ms':>8s} {'x bound':>7s} "
             f"{'x fixed':>7s} | {'cpu ms':>7s} {'cpu bnd':>7s} {'x bound':>7s} {'x fixed':>7s}"]
    for kind, r in RESULTS.items():
        lines.append(f"{kind:12s} {r['ms']:9.1f} {1e3 / r['ms']:9.2f} {r['gflop']:6.2f} {r['bound_ms']:8.1f} "
                     f"{r['ms'] / r['bound_ms']:7.2f} {r['ms'] / fixed:7.2f} | {r['cpu_ms']:7.1f} "
                     f"{r['bound_cpu_ms']:7.1f} {r['cpu_ms'] / r['bound_cpu_ms']:7.2f} {r['cpu_ms'] / fixed_cpu:7.2f}")
    lines.append("asserted, 1 thread, CPU: " + ", ".join(
        f"{k} {r['cpu1_ms']:.0f} ms = {r['cpu1_ms'] / r['bound1_ms']:.2f}x bound" for k, r in RESULTS.items()))
    lines.append(path_line(RESULTS.get("fixed-fused"), RESULTS.get("fixed-eager")))
    lines.append("goals: fixed <= 2.0x bound (1.5x at first); tawm-euler/fixed <= 1.15; tawm-rk4/fixed <= 2.5")
    if RESULTS["fixed"]["ms"] > 2.0 * RESULTS["fixed"]["bound_ms"]:
        learner, batch = _setup("fixed")
        lines.append("the default update is above 2.0x its bound; where its time goes (torch.profiler, 3 updates):")
        lines.append(torch_profile_table(lambda: learner.update(batch)))
    print("\n".join(lines))
    slower = {k: RESULTS[k]["cpu1_ms"] / RESULTS["fixed"]["cpu1_ms"] for k in MAX_X_FIXED if k in RESULTS}
    assert all(x <= MAX_X_FIXED[k] for k, x in slower.items()), f"time-aware / fixed update: {slower}"


def test_stacking_bound(threads):
    """The stacked-training goal (≥ 1.5× separate processes) against what this CPU allows."""
    rows = []
    for kind in ("fixed", "tawm-euler"):
        learner, batch = _setup(kind)
        one = SimpleNamespace(obs=batch.obs[:, :1], action=batch.action[:, :1], reward=batch.reward[:, :1],
                              dt=batch.dt[:1])
        for _ in range(2):
            learner.update(batch)
            learner.update(one)
        full = sorted(_cpu_seconds(learner.update, batch) for _ in range(9))[4]
        single = sorted(_cpu_seconds(learner.update, one) for _ in range(9))[4]
        rows.append((kind, full, single, full / max(full - single, 1e-9)))
    print(f"\nstacking bound, {threads} thread(s), CPU-time medians of 9 updates each (preset 1, horizon {H}):")
    print(f"{'kind':12s} {'batch 256 ms':>12s} {'batch 1 ms':>10s} {'shared share':>12s} {'bound x':>7s}")
    for kind, full, single, bound in rows:
        print(f"{kind:12s} {1e3 * full:12.1f} {1e3 * single:10.1f} {single / full:12.0%} {bound:7.2f}")
    best = max(r[3] for r in rows)
    verdict = "reachable in principle" if best >= 1.5 else "unreachable on this CPU (stacking is not built)"
    print(f"goal: stacked K models >= 1.5x separate processes: bound {best:.2f}x: {verdict}; the best arrangement of "
          "separate processes here is one 1-thread process per core, so the 1-thread bound is the one that counts "
          "(CPU time at 2 threads includes OpenMP's spin-waits)")
    assert all(0 < r[2] < r[1] for r in rows), "a batch-1 update should cost less than a batch-256 one"
