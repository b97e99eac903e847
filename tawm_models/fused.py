"""LayerNorm -> affine -> Mish as one CPU kernel, forward and backward (TD-MPC2's hidden layer).

C, compiled once per machine and loaded with ctypes; :func:`ln_mish` uses it where :func:`enabled`
says so, else the eager ops, which agree to float32 rounding (docs/decisions.md).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import torch
import torch.nn.functional as F

from tawm_models.activations import mish

_SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <omp.h>

/* exp(x) for -87 <= x <= 20 (arguments are clamped to it) without a libm call, so the loops
   around it vectorise: x = n ln2 + r with |r| <= ln2 / 2 (ln2 split in two for an exact n ln2),
   exp(r) by Cephes' degree-6 polynomial, 2^n from the exponent bits: within 1.02 ulp of
   the exact exp over the range (checked every 1e-5). */
static inline float exp_vec(float x) {
    x = x < -87.f ? -87.f : (x > 20.f ? 20.f : x);  /* GCC 12 does not vectorise fminf/fmaxf */
    const float n = floorf(fmaf(x, 1.44269504088896341f, 0.5f));
    float r = fmaf(n, -0.693359375f, x);
    r = fmaf(n, 2.12194440e-4f, r);
    float p = 1.9875691500e-4f;
    p = fmaf(p, r, 1.3981999507e-3f);
    p = fmaf(p, r, 8.3334519073e-3f);
    p = fmaf(p, r, 4.1665795894e-2f);
    p = fmaf(p, r, 1.6666665459e-1f);
    p = fmaf(p, r, 5.0000001201e-1f);
    p = fmaf(p * r, r, r) + 1.f;
    union { int32_t i; float f; } scale = {.i = ((int32_t)n + 127) << 23};
    return p * scale.f;
}

/* mish(u) with e = exp(min(u, 20)): tanh(softplus(u)) = n / (n + 2), n = e (e + 2);
   above u = 20 the ratio is 1 in float32, and the clamp keeps e finite. */
#define MISH_T(u, e, n, inv) float e = exp_vec(u); float n = e * (e + 2.f); \
                             float inv = 1.f / (n + 2.f);

void ln_mish_forward(const float *x, const float *w, const float *b, float *y, float *mean,
                     float *rstd, int64_t groups, int64_t rows, int64_t h, float eps, int nt) {
    #pragma omp parallel for num_threads(nt) schedule(static) if (nt > 1)
    for (int64_t r = 0; r < groups * rows; ++r) {
        const float *xr = x + r * h, *wr = w + (r / rows) * h, *br = b + (r / rows) * h;
        float *yr = y + r * h;
        float s = 0.f, v = 0.f;
        #pragma omp simd reduction(+:s)
        for (int64_t j = 0; j < h; ++j) s += xr[j];
        const float mu = s / (float)h;
        #pragma omp simd reduction(+:v)
        for (int64_t j = 0; j < h; ++j) { float d = xr[j] - mu; v += d * d; }
        const float rs = 1.f / sqrtf(v / (float)h + eps);
        mean[r] = mu; rstd[r] = rs;
        #pragma omp simd
        for (int64_t j = 0; j < h; ++j) {
            float u = (xr[j] - mu) * rs * wr[j] + br[j];
            MISH_T(u, e, n, inv)
            yr[j] = u * n * inv;
        }
    }
}

/* dw_part, db_part: (nt, groups, h) zeros; the caller sums them over threads. */
void ln_mish_backward(const float *x, const float *w, const float *b, const float *mean,
                      const float *rstd, const float *g, float *dx, float *dw_part,
                      float *db_part, int64_t groups, int64_t rows, int64_t h, int nt) {
    #pragma omp parallel num_threads(nt) if (nt > 1)
    {
        const int tid = omp_get_thread_num();
        float *dwp = dw_part + (int64_t)tid * groups * h, *dbp = db_part + (int64_t)tid * groups * h;
        #pragma omp for schedule(static)
        for (int64_t r = 0; r < groups * rows; ++r) {
            const int64_t gi = r / rows;
            const float *xr = x + r * h, *gr = g + r * h, *wr = w + gi * h, *br = b + gi * h;
            float *dxr = dx + r * h, *dwr = dwp + gi * h, *dbr = dbp + gi * h;
            const float mu = mean[r], rs = rstd[r];
            float s1 = 0.f, s2 = 0.f;
            #pragma omp simd reduction(+:s1, s2)
            for (int64_t j = 0; j < h; ++j) {
                float xh = (xr[j] - mu) * rs;
                float u = xh * wr[j] + br[j];
                MISH_T(u, e, n, inv)
                float dm = n * inv + u * 4.f * e * (e + 1.f) * inv * inv;
                float gu = gr[j] * dm;
                dwr[j] += gu * xh;
                dbr[j] += gu;
                float gx = gu * wr[j];
                dxr[j] = gx;
                s1 += gx;
                s2 += gx * xh;
            }
            s1 /= (float)h; s2 /= (float)h;
            #pragma omp simd
            for (int64_t j = 0; j < h; ++j) {
                float xh = (xr[j] - mu) * rs;
                dxr[j] = rs * (dxr[j] - s1 - xh * s2);
            }
        }
    }
}
"""

# Not -ffast-math: its crtfastmath.o turns on flush-to-zero for the whole process (MuJoCo, NumPy).
_FLAGS = ["-O3", "-march=native", "-mprefer-vector-width=512", "-fno-math-errno", "-fno-trapping-math",
          "-fassociative-math", "-fno-signed-zeros", "-freciprocal-math", "-fopenmp", "-shared", "-fPIC"]
_LIB: ctypes.CDLL | None | bool = None  # None: not tried yet; False: unavailable


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "tawm_models"


def _cpu_key() -> str:
    """The compiled code is -march=native: key it by the CPU's feature flags too."""
    try:
        flags = next(line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags"))
    except (OSError, StopIteration):
        flags = sys.platform
    return hashlib.sha256((_SOURCE + " ".join(_FLAGS) + flags).encode()).hexdigest()[:16]


def _build() -> ctypes.CDLL | bool:
    if not sys.platform.startswith("linux"):
        return False
    lib_path = _cache_dir() / f"ln_mish_{_cpu_key()}.so"
    if not lib_path.exists():
        try:
            lib_path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=lib_path.parent) as tmp:
                src, out = Path(tmp) / "ln_mish.c", Path(tmp) / "ln_mish.so"
                src.write_text(_SOURCE)
                cmd = [os.environ.get("CC", "cc"), *_FLAGS, str(src), "-o", str(out), "-lm"]
                subprocess.run(cmd, check=True, capture_output=True, timeout=120)
                os.replace(out, lib_path)  # atomic: concurrent builders never see half a file
        except (OSError, subprocess.SubprocessError):
            return False
    try:
        lib = ctypes.CDLL(str(lib_path))
    except OSError:
        return False
    i64, f32, ptr = ctypes.c_int64, ctypes.c_float, ctypes.c_void_p
    lib.ln_mish_forward.argtypes = [ptr] * 6 + [i64, i64, i64, f32, ctypes.c_int]
    lib.ln_mish_backward.argtypes = [ptr] * 9 + [i64, i64, i64, ctypes.c_int]
    return lib


def available() -> bool:
    """Whether the fused CPU kernel could be built and loaded on this machine."""
    global _LIB
    if _LIB is None:
        _LIB = _build()
    return _LIB is not False


_FORCED: bool | None = None  # set by use(): overrides TAWM_FUSED in this process
_CHOICE: dict | None = None  # the measured choice, once read or made in this process


def _time_ms(on: bool, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, g: torch.Tensor) -> float:
    times = []
    for i in range(13):
        start = time.perf_counter()
        x.grad = w.grad = b.grad = None
        with use(on):
            ln_mish(x, w, b).backward(g)
        if i >= 3:  # warm-up first
            times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2] * 1e3


def _busy() -> bool:
    """Whether other work holds half the cores or more: a measurement then must not decide."""
    try:
        return os.getloadavg()[0] >= 0.5 * (os.cpu_count() or 1)
    except (AttributeError, OSError):  # no load average on this platform
        return False


def choice() -> dict:
    """The measured default ``{"fused", "fused_ms", "eager_ms", "threads"}``, once per machine and threads.

    On a busy machine (:func:`_busy`) nothing is kept and the kernel holds for this process, so
    processes started together take one path.
    """
    global _CHOICE
    threads = torch.get_num_threads()
    if _CHOICE is not None and _CHOICE["threads"] == threads:
        return _CHOICE
    if not available():
        return {"fused": False, "fused_ms": None, "eager_ms": None, "threads": threads}
    path = _cache_dir() / f"ln_mish_{_cpu_key()}_choice_t{threads}.json"
    try:
        _CHOICE = json.loads(path.read_text())
        return _CHOICE
    except (OSError, ValueError):
        pass
    if _busy():
        _CHOICE = {"fused": True, "fused_ms": None, "eager_ms": None, "threads": threads, "busy": True}
        return _CHOICE
    with torch.inference_mode(False), torch.enable_grad():  # the first call may come from the planner
        gen = torch.Generator().manual_seed(0)
        x, g = torch.randn(1024, 512, generator=gen).requires_grad_(), torch.randn(1024, 512, generator=gen)
        w, b = (torch.randn(512, generator=gen).requires_grad_() for _ in range(2))
        fused_ms, eager_ms = _time_ms(True, x, w, b, g), _time_ms(False, x, w, b, g)
        fused_ms = min(fused_ms, _time_ms(True, x, w, b, g))  # interleaved: a load spike hits both
        eager_ms = min(eager_ms, _time_ms(False, x, w, b, g))
    _CHOICE = {"fused": fused_ms < eager_ms, "fused_ms": fused_ms, "eager_ms": eager_ms, "threads": threads}
    try:  # the first writer wins: processes started together keep one choice
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(_CHOICE))
        os.link(tmp, path)
    except OSError:
        with contextlib.suppress(OSError, ValueError):
            _CHOICE = json.loads(path.read_text())
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
    return _CHOICE


def enabled() -> bool:
    """Whether :func:`ln_mish` runs the kernel: :func:`use`, else ``TAWM_FUSED``, else :func:`choice`."""
    if _FORCED is not None:
        on = _FORCED
    elif os.environ.get("TAWM_FUSED") in ("0", "1"):
        on = os.environ["TAWM_FUSED"] == "1"
    else:
        on = choice()["fused"]
    return on and available()


def decided_by() -> str:
    """What sets :func:`enabled` now: ``"use()"``, ``"TAWM_FUSED"``, ``"measurement"`` or ``"no kernel"``."""
    if not available():
        return "no kernel"
    if _FORCED is not None:
        return "use()"
    return "TAWM_FUSED" if os.environ.get("TAWM_FUSED") in ("0", "1") else "measurement"


@contextlib.contextmanager
def use(on: bool) -> Iterator[None]:
    """Within the block, run the kernel (``on``) or the eager ops, whatever TAWM_FUSED says."""
    global _FORCED
    saved, _FORCED = _FORCED, on
    try:
        yield
    finally:
        _FORCED = saved


def _p(t: torch.Tensor) -> ctypes.c_void_p:
    return ctypes.c_void_p(t.data_ptr())


class _LnMish(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, w, b, eps):
        groups, h = w.shape[0], w.shape[-1]
        rows = x.numel() // (groups * h)
        y = torch.empty_like(x)
        mean = torch.empty(groups * rows, dtype=x.dtype)
        rstd = torch.empty_like(mean)
        _LIB.ln_mish_forward(_p(x), _p(w), _p(b), _p(y), _p(mean), _p(rstd), groups, rows, h, eps,
                             torch.get_num_threads())
        ctx.save_for_backward(x, w, b, mean, rstd)
        ctx.shape = (groups, rows, h)
        return y

    @staticmethod
    def backward(ctx, grad):
        x, w, b, mean, rstd = ctx.saved_tensors
        groups, rows, h = ctx.shape
        nt = torch.get_num_threads()
        grad = grad.contiguous()
        dx = torch.empty_like(x)
        parts = torch.zeros(2, nt, groups, h, dtype=x.dtype)
        _LIB.ln_mish_backward(_p(x), _p(w), _p(b), _p(mean), _p(rstd), _p(grad), _p(dx), _p(parts[0]), _p(parts[1]),
                              groups, rows, h, nt)
        dw, db = parts.sum(1)
        return dx, dw.view_as(w), db.view_as(b), None


def ln_mish(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    """``mish(layer_norm(x) * weight + bias)`` over the last dimension.

    ``x`` is (..., h) with ``weight``/``bias`` of shape (h,), or (G, ..., h) with per-group
    parameters of shape (G, 1, h) (an ensemble's heads).
    """
    fused = (x.device.type == "cpu" and x.dtype == torch.float32 and weight.dtype == torch.float32
             and x.is_contiguous() and enabled())
    if not fused:
        if weight.dim() == 1:
            return mish(F.layer_norm(x, x.shape[-1:], weight, bias, eps))
        return mish(torch.addcmul(bias, F.layer_norm(x, x.shape[-1:], eps=eps), weight))
    w = weight.reshape(-1, x.shape[-1]).contiguous()
    b = bias.reshape(-1, x.shape[-1]).contiguous()
    return _LnMish.apply(x, w, b, eps)
