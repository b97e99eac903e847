"""A matmul FLOP bound for any torch computation: record the matmuls it runs, time them alone.

No implementation of ``fn`` can be faster than its matmuls alone, so their summed replay time is
the bound the benchmarks compare against.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch.utils._python_dispatch import TorchDispatchMode

_aten = torch.ops.aten
# op -> (index of the first matrix operand, number of matrix operands)
_MATMULS = {
    _aten.mm.default: 0, _aten.addmm.default: 1, _aten.bmm.default: 0, _aten.baddbmm.default: 1,
    _aten.mv.default: 0, _aten.addmv.default: 1,
}


@dataclass(frozen=True)
class Matmul:
    """One matrix product: batch E, (M x K) @ (K x N), with the operands' strides."""

    batch: int
    m: int
    k: int
    n: int
    a_stride: tuple[int, ...]
    b_stride: tuple[int, ...]

    @property
    def macs(self) -> int:
        return self.batch * self.m * self.k * self.n


def _describe(func, args) -> Matmul:
    i = _MATMULS[func]
    a, b = args[i], args[i + 1]
    if a.dim() == 3:
        return Matmul(a.shape[0], a.shape[1], a.shape[2], b.shape[2], tuple(a.stride()), tuple(b.stride()))
    if b.dim() == 1:  # matrix @ vector
        return Matmul(1, a.shape[0], a.shape[1], 1, tuple(a.stride()), (1, 1))
    return Matmul(1, a.shape[0], a.shape[1], b.shape[1], tuple(a.stride()), tuple(b.stride()))


class _Recorder(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.records: Counter[Matmul] = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func in _MATMULS:
            self.records[_describe(func, args)] += 1
        return func(*args, **(kwargs or {}))


def record_matmuls(fn: Callable[[], object]) -> Counter[Matmul]:
    """The matrix products ``fn()`` executes (forward and backward), with their counts."""
    with _Recorder() as rec:
        fn()
    return rec.records


def total_macs(records: Counter[Matmul]) -> int:
    return sum(r.macs * c for r, c in records.items())


def _operands(r: Matmul, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    def make(shape: tuple[int, ...], stride: tuple[int, ...]) -> torch.Tensor:
        # Keep transposed layouts (they change the kernel); expanded operands replay contiguous.
        if len(stride) == len(shape) and all(s > 0 for s in stride):
            return torch.empty_strided(shape, stride, device=device).normal_()
        return torch.randn(shape, device=device)

    if r.batch > 1 or len(r.a_stride) == 3:
        return make((r.batch, r.m, r.k), r.a_stride), make((r.batch, r.k, r.n), r.b_stride)
    if r.n == 1 and r.b_stride == (1, 1):
        return make((r.m, r.k), r.a_stride), torch.randn(r.k, device=device)
    return make((r.m, r.k), r.a_stride), make((r.k, r.n), r.b_stride)


def time_matmuls(records: Counter[Matmul], repeats: int = 5, device: str | torch.device = "cpu",
                 timer: Callable[[], float] = time.perf_counter) -> float:
    """Seconds to run every recorded product once per count: best of ``repeats`` per shape.
    ``timer=time.process_time`` measures CPU time (robust to other load with one thread)."""
    device = torch.device(device)
    total = 0.0
    for r, count in records.items():
        a, b = _operands(r, device)
        op = torch.bmm if a.dim() == 3 else (torch.mv if b.dim() == 1 else torch.mm)
        op(a, b)  # warm-up (allocations, kernel selection)
        best = float("inf")
        for _ in range(repeats):
            if device.type == "cuda":
                torch.cuda.synchronize()
            start = timer()
            for _ in range(count):
                op(a, b)
            if device.type == "cuda":
                torch.cuda.synchronize()
            best = min(best, timer() - start)
        total += best
    return total
