"""MPPI plan latency at TD-MPC2's settings, preset 1, against a matmul FLOP bound
measured in the same run; and the settings at which planning keeps up with a 20 ms period.

Run: .venv/bin/pytest benchmarks/test_bench_planner.py -m benchmark --benchmark-enable -p no:cacheprovider -s

The bound: every matrix product one plan executes is recorded with its shapes (the planner runs
under ``torch.inference_mode``, where ``aten.linear`` reaches the recorder undecomposed: it is
counted as the (M×K)·(K×N) product it is), then each is replayed alone on fresh tensors of those
shapes in this process (``tawm_models.flops.time_matmuls``); their sum is what the plan would
take if everything but its matmuls were free. Wall times are pytest-benchmark medians; ``cpu``
columns are CPU-time medians, which with one thread stay meaningful while other jobs share the
cores. Threads: ``$TAWM_BENCH_THREADS`` (default: torch's). ``fixed`` and ``tawm-euler`` take the
default path (``tawm_models.fused.enabled()``); ``fixed-fused`` and ``fixed-eager`` are the same
plan with the fused LayerNorm+Mish kernel forced on and off, so the report says whether the default
is the faster path.
Goals: plan ≤ 1.3× its bound at first, ≤ 1.8× now. Asserted on one thread's CPU time
(``benchmarks.report.one_thread_cpu``), with margins for a busy 2-core machine: each plan ≤
MAX_X_BOUND × its bound, the time-aware plan ≤ 1.6× the fixed one, the cheapest setting ≤ 0.5×
TD-MPC2's, and 4 batched environments ≤ 1.1× one's time per environment.
"""

from __future__ import annotations

import contextlib
import time
from collections import Counter

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

import tawm_models.fused as fused
from benchmarks.report import one_thread, one_thread_cpu, path_line, torch_profile_table
from tawm_models.config import ModelConfig
from tawm_models.flops import _MATMULS, Matmul, _describe, time_matmuls, total_macs
from tawm_models.planner import MPPI, MPPIConfig
from tawm_models.planner_models import WorldModelPlanning
from tawm_models.world_model import WorldModel

pytestmark = pytest.mark.benchmark
CONTROL_DT = 0.0125
VARIANTS = {"fixed": (False, None), "tawm-euler": (True, None), "fixed-fused": (False, True),
            "fixed-eager": (False, False)}  # None: default path
# (iterations, samples, elites, policy trajectories, horizon): TD-MPC2's first, then cheaper ones.
SETTINGS = [(6, 512, 64, 24, 3), (4, 256, 32, 12, 3), (3, 128, 16, 8, 3), (2, 128, 16, 8, 3),
            (2, 64, 8, 4, 3), (1, 64, 8, 4, 3), (2, 32, 4, 4, 3)]
RESULTS: dict[str, dict] = {}
# At 1 thread, idle, the default plan measured 1.46-1.73x its bound, eager forced 2.10-2.24x
# (README, Benchmarks); beside the study (load ~8 on 2 cores, 2026-12-22) 1.56-1.62x, eager 3.48x.
# Time-aware / fixed: 1.03 there (bound 1.6); cheapest / TD-MPC2's settings 0.054 (bound 0.5);
# 4 batched environments / 1, per environment, 0.90 (bound 1.1).
MAX_X_BOUND = {"fixed": 3.0, "tawm-euler": 3.0, "fixed-fused": 3.0, "fixed-eager": 5.0}



class _Recorder(TorchDispatchMode):
    """Matrix products with their shapes, ``aten.linear`` included (inference mode)."""

    def __init__(self) -> None:
        super().__init__()
        self.records: Counter[Matmul] = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func is torch.ops.aten.linear.default:
            x, w = args[0], args[1]
            k = x.shape[-1]
            self.records[Matmul(1, x.numel() // k, k, w.shape[0], (k, 1), (1, k))] += 1  # x @ W.T
        elif func in _MATMULS:
            self.records[_describe(func, args)] += 1
        return func(*args, **(kwargs or {}))


def _planner(time_aware: bool, cfg: MPPIConfig, n_envs: int = 1) -> tuple[MPPI, torch.Tensor]:
    torch.manual_seed(0)
    model = WorldModel(ModelConfig(preset=1), 39, 4, time_aware=time_aware, train_dt=None if time_aware else CONTROL_DT)
    with torch.no_grad():  # the init zeroes the reward and Q output layers: give them its scale
        model._reward[-1].weight.normal_(0, 0.02)
        model._Qs.out_weight.normal_(0, 0.02)
    planning = WorldModelPlanning(model.eval(), "time-aware" if time_aware else "direct")
    return MPPI(planning, cfg, n_envs=n_envs), torch.randn(n_envs, 39)


def _one_thread_ms(fn, n: int = 7) -> float:
    """CPU-time median of ``fn`` at one torch thread, in ms (after one warm-up call)."""
    with one_thread():
        fn()
        return _cpu_median(fn, n) * 1e3


def _cpu_median(fn, n: int = 7, timer=time.process_time) -> float:
    times = []
    for _ in range(n):
        start = timer()
        fn()
        times.append(timer() - start)
    return sorted(times)[n // 2]


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_plan_latency_vs_matmul_bound(benchmark, variant, threads):
    time_aware, use_fused = VARIANTS[variant]
    if use_fused is not None and not fused.available():
        pytest.skip("the fused kernel cannot be built here")
    with contextlib.nullcontext() if use_fused is None else fused.use(use_fused):
        planner, obs = _planner(time_aware, MPPIConfig())
        plan = lambda: planner.plan(obs, CONTROL_DT)  # noqa: E731
        plan()
        with _Recorder() as rec:
            plan()
        bound = time_matmuls(rec.records)
        benchmark.pedantic(plan, rounds=7, warmup_rounds=1, iterations=1)
        bound = min(bound, time_matmuls(rec.records))  # best of before and after: the machine is shared
        cpu = _cpu_median(plan)
        bound_cpu = min(time_matmuls(rec.records, timer=time.process_time) for _ in range(2))
        cpu1, bound1 = one_thread_cpu(plan, rec.records)
    median = benchmark.stats.stats.median
    RESULTS[variant] = {"ms": median * 1e3, "bound_ms": bound * 1e3, "cpu_ms": cpu * 1e3,
                        "bound_cpu_ms": bound_cpu * 1e3, "gflop": 2 * total_macs(rec.records) / 1e9,
                        "cpu1_ms": cpu1 * 1e3, "bound1_ms": bound1 * 1e3}
    benchmark.extra_info.update(RESULTS[variant], threads=threads, ratio_to_bound=median / bound)
    assert cpu1 / bound1 <= MAX_X_BOUND[variant], f"{variant} plan {cpu1 / bound1:.2f}x its bound (1 thread, CPU)"


def test_settings_that_keep_up_with_20ms(threads):
    """Latency of cheaper MPPI settings (one environment) and of batching environments. A
    controller needs the wall time (it decides "keeps up"); CPU time is shown beside it."""
    cpus: list[float] = []
    lines = [f"\nMPPI settings vs a 20 ms control period (preset 1, fixed-Δt model, {threads} thread(s)); medians",
             f"{'iter':>4s} {'samples':>7s} {'elites':>6s} {'pi':>3s} {'H':>2s} {'wall ms':>8s} {'cpu ms':>7s} "
             f"{'keeps up':>8s}"]
    for it, n, k, p, h in SETTINGS:
        planner, obs = _planner(False, MPPIConfig(iterations=it, num_samples=n, num_elites=k, num_pi_trajs=p, horizon=h))
        plan = lambda planner=planner, obs=obs: planner.plan(obs, CONTROL_DT)  # noqa: E731
        plan()
        wall, cpu = _cpu_median(plan, timer=time.perf_counter) * 1e3, _cpu_median(plan) * 1e3
        lines.append(f"{it:4d} {n:7d} {k:6d} {p:3d} {h:2d} {wall:8.1f} {cpu:7.1f} {'yes' if wall <= 20 else 'no':>8s}")
        cpus.append(_one_thread_ms(plan))
    lines.append("batched environments at TD-MPC2's settings (one model call for all their samples), wall:")
    per_env = {}
    for envs in (1, 4):
        planner, obs = _planner(False, MPPIConfig(), n_envs=envs)
        planner.plan(obs, CONTROL_DT)
        ms = _cpu_median(lambda planner=planner, obs=obs: planner.plan(obs, CONTROL_DT), n=3, timer=time.perf_counter) * 1e3
        lines.append(f"  {envs} environment(s): {ms:.0f} ms per plan, {ms / envs:.0f} ms per environment")
        per_env[envs] = _one_thread_ms(lambda planner=planner, obs=obs: planner.plan(obs, CONTROL_DT), n=3) / envs
    print("\n".join(lines))
    # The cheapest setting scores 1/48 of TD-MPC2's samples; batching shares the per-call overhead.
    print(f"asserted, 1 thread, CPU: cheapest / TD-MPC2's settings {cpus[-1] / cpus[0]:.3f} (<= 0.5); "
          f"4 batched environments / 1, per environment, {per_env[4] / per_env[1]:.2f} (<= 1.1)")
    assert cpus[-1] <= 0.5 * cpus[0], f"cheapest setting {cpus[-1]:.1f} ms vs TD-MPC2's {cpus[0]:.1f} ms"
    assert per_env[4] <= 1.1 * per_env[1], f"batched: {per_env[4]:.0f} ms per environment vs {per_env[1]:.0f} alone"


def test_report(threads):
    """The numbers: plan latency, FLOP bound and their ratio, from the runs above."""
    if "fixed" not in RESULTS:
        pytest.skip("run with the latency benchmarks")
    lines = [f"\nMPPI plan at TD-MPC2's settings (6 x 512 samples, 64 elites, 24 policy trajectories, horizon 3), "
             f"preset 1, one environment, {threads} thread(s), fp32; wall (median) | CPU time (median)",
             f"{'variant':12s} {'plan ms':>8s} {'GFLOP':>6s} {'bound ms':>8s} {'x bound':>7s} | "
             f"{'cpu ms':>7s} {'cpu bnd':>7s} {'x bound':>7s}"]
    for name, r in RESULTS.items():
        lines.append(f"{name:12s} {r['ms']:8.1f} {r['gflop']:6.2f} {r['bound_ms']:8.1f} {r['ms'] / r['bound_ms']:7.2f} | "
                     f"{r['cpu_ms']:7.1f} {r['bound_cpu_ms']:7.1f} {r['cpu_ms'] / r['bound_cpu_ms']:7.2f}")
    lines.append(path_line(RESULTS.get("fixed-fused"), RESULTS.get("fixed-eager")))
    lines.append("goals: plan <= 1.8x bound (1.3x at first)")
    if RESULTS["fixed"]["ms"] > 1.8 * RESULTS["fixed"]["bound_ms"]:
        planner, obs = _planner(False, MPPIConfig())
        lines.append("the default plan is above 1.8x its bound; where its time goes (torch.profiler, 3 plans):")
        lines.append(torch_profile_table(lambda: planner.plan(obs, CONTROL_DT)))
    print("\n".join(lines))
    lines = ["asserted, 1 thread, CPU: " + ", ".join(
        f"{k} {r['cpu1_ms']:.0f} ms = {r['cpu1_ms'] / r['bound1_ms']:.2f}x bound" for k, r in RESULTS.items())]
    print("\n".join(lines))
    if "tawm-euler" in RESULTS:  # same work plus a Δt input
        x = RESULTS["tawm-euler"]["cpu1_ms"] / RESULTS["fixed"]["cpu1_ms"]
        assert x <= 1.6, f"time-aware plan {x:.2f}x the fixed one"
