"""Live sEMG latency: from an outlet's ``push_chunk`` to the sample reaching the controller.

An LSL outlet pushes 2 kHz sEMG in 10 ms chunks (what amplifier software does); the runtime's
inlet (:class:`aanexo.emg.lsl.LslInlet`) is read by a loop at the runtime's 250 Hz, as
``aanexo run --emg lsl:NAME`` does. Each sample's latency is the time from the push of its
chunk to the tick that hands it to the controller; the tick rate adds up to 4 ms by itself.
All on this machine (``LSLAPICFG``: ResolveScope = machine). Run: ``python
benchmarks/lsl_latency.py [--seconds 30]``; results in benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import threading
import time
from pathlib import Path

os.environ.setdefault(
    "LSLAPICFG", str(Path(__file__).resolve().parents[1] / "tests" / "data" / "lsl_api.cfg")
)

import numpy as np  # noqa: E402


def main() -> None:
    import pylsl

    from aanexo.emg.lsl import LslInlet

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--rate", type=float, default=250.0, help="the reading loop's rate")
    args = ap.parse_args()
    fs, chunk = 2000.0, 20
    info = pylsl.StreamInfo("aanexo-latency", "EMG", 1, fs, pylsl.cf_double64, "aanexo-lat")
    outlet = pylsl.StreamOutlet(info, chunk_size=chunk)
    pushed: dict[int, float] = {}
    stop = threading.Event()

    def push() -> None:
        k, t0 = 0, time.perf_counter()
        while not stop.is_set():
            due = t0 + (k + chunk) / fs
            time.sleep(max(0.0, due - time.perf_counter()))
            # The sample values carry their index, so the reader can find the push time.
            outlet.push_chunk([[float(i)] for i in range(k, k + chunk)], pylsl.local_clock())
            pushed[k] = time.perf_counter()
            k += chunk

    inlet = LslInlet("lsl:aanexo-latency", fs)
    th = threading.Thread(target=push, daemon=True)
    th.start()
    origin = time.perf_counter()
    inlet.start(origin)
    lat = []
    period = 1.0 / args.rate
    k = 0
    while time.perf_counter() - origin < args.seconds:
        k += 1
        time.sleep(max(0.0, origin + k * period - time.perf_counter()))
        x, _, _ = inlet.take(time.perf_counter() - origin + 1.0)
        now = time.perf_counter()
        for v in x:
            first = int(v) - int(v) % chunk
            if first in pushed:
                lat.append(now - pushed[first])
    stop.set()
    inlet.close()
    lat_ms = np.array(lat[int(2 * fs) :]) * 1e3  # after the first 2 s
    p = np.percentile(lat_ms, [50, 99, 99.9])
    print(f"{len(lat_ms)} samples at {fs:g} Hz in {chunk}-sample chunks, read at {args.rate:g} Hz:")
    print(
        f"  push -> controller latency (ms): p50 {p[0]:.2f}  p99 {p[1]:.2f}  "
        f"p99.9 {p[2]:.2f}  max {lat_ms.max():.2f}"
    )


if __name__ == "__main__":
    main()
