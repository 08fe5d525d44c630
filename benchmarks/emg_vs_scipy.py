"""sEMG effort for 90 s at 2000 Hz: aanexo beside scipy and beside a plain-Python loop, in one
process.

- aanexo, whole recording: ``MuscleEffort.process`` (the causal streaming path, in Rust).
- aanexo, streaming: the same samples pushed in 1 ms blocks (2 samples), as a live loop would.
- scipy, whole array: ``sosfilt`` plus a sliding RMS by cumulative sums, and the running maximum
  (``np.maximum.accumulate``) — the vectorised way, with no signal checks.
- plain Python: the same per-sample arithmetic in a Python loop.

    python benchmarks/emg_vs_scipy.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import signal as sps

import aanexo
from aanexo.emg import MuscleEffort

FS = 2000.0
N = int(90 * FS)
W = int(0.2 * FS)


def scipy_whole(x: np.ndarray, sos: np.ndarray) -> np.ndarray:
    f = sps.sosfilt(sos, x - x[0])
    c = np.concatenate([[0.0], np.cumsum(f * f)])
    k = np.arange(1, len(f) + 1)
    lo = np.maximum(k - W, 0)
    rms = np.sqrt((c[k] - c[lo]) / (k - lo))
    beta = np.maximum.accumulate(np.where(k >= W, rms, 0.0))
    return np.divide(rms, beta, out=np.zeros_like(rms), where=beta > 0)


def python_loop(x: np.ndarray, sos: np.ndarray) -> np.ndarray:
    secs = [list(r) for r in sos]
    z = [[0.0, 0.0] for _ in secs]
    buf = [0.0] * W
    s, beta, x0 = 0.0, 0.0, x[0]
    out = []
    for n, v in enumerate(x.tolist()):
        v -= x0
        for (b0, b1, b2, _, a1, a2), zz in zip(secs, z, strict=True):
            y = b0 * v + zz[0]
            zz[0] = b1 * v - a1 * y + zz[1]
            zz[1] = b2 * v - a2 * y
            v = y
        sq = v * v
        s += sq - buf[n % W]
        buf[n % W] = sq
        rms = (max(s, 0.0) / min(n + 1, W)) ** 0.5
        if n + 1 >= W and rms > beta:
            beta = rms
        out.append(rms / beta if beta > 0 else 0.0)
    return np.array(out)


def best(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    x = np.random.default_rng(0).standard_normal(N) * 0.1 + 0.5
    est = MuscleEffort(FS)
    sos = est.sos

    def streaming():
        est.reset()
        for k in range(0, N, 2):
            est.push(x[k : k + 2])

    t_whole = best(lambda: est.process(x), args.repeat)
    t_scipy = best(lambda: scipy_whole(x, sos), args.repeat)
    t_stream = best(streaming, max(1, args.repeat // 2))
    t_py = best(lambda: python_loop(x, sos), 1)
    a_ours = est.process(x).alpha
    a_ref = scipy_whole(x, sos)
    print(f"aanexo {aanexo.__version__}: effort of 90 s at 2000 Hz ({N} samples), one channel")
    print(f"{'method':<36} {'time ms':>9} {'M samples/s':>12}")
    for name, t in (
        ("aanexo process (Rust, whole)", t_whole),
        ("scipy sosfilt + cumsum RMS + max", t_scipy),
        ("aanexo push, 2-sample blocks", t_stream),
        ("plain Python per-sample loop", t_py),
    ):
        print(f"{name:<36} {t * 1e3:9.2f} {N / t / 1e6:12.2f}")
    print(f"scipy / aanexo whole-recording time: {t_scipy / t_whole:.2f}")
    print(f"max |alpha difference| aanexo vs scipy way: {np.abs(a_ours - a_ref).max():.2e}")


if __name__ == "__main__":
    main()
