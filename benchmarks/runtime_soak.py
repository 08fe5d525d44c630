"""The real-time loop on this machine: sessions on simulated RMD-X8 motors over python-can's
virtual bus, at the default rate (250 Hz, one bus) and at 1 kHz (one motor a bus, four buses).
Reports period jitter, wake-up latency and the tick's Python-side compute time (p50/p99/p99.9/
max), deadline misses, late replies and CPU use (the whole process: loop, log writer and the
simulated motors' threads).

Run: ``python benchmarks/runtime_soak.py [--seconds 60]``. Results go in benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

from aanexo.runtime.rig import Rig
from aanexo.runtime.session import Session, prepare
from aanexo.scenario import Scenario

MOTORS = "".join(
    f'[[motors]]\njoint = {j}\ncan_id = {j}\nmodel = "rmd-x8-v2"\nbus = {{bus{j}}}\n\n'
    for j in range(1, 5)
)


def rig(buses: int, rate: float) -> Rig:
    text = "".join(
        f'[[buses]]\ninterface = "virtual"\nchannel = "soak{k}"\nbitrate = 1000000\n\n'
        for k in range(buses)
    )
    text += MOTORS.format(**{f"bus{j}": 1 + (j - 1) % buses for j in range(1, 5)})
    status = 1 if buses == 1 else 4
    text += f"[runtime]\nrate_hz = {rate}\nstatus_every = {status}\n"
    return Rig.from_text(text, source=f"soak-{buses}-buses")


def soak(rate: float, buses: int, seconds: float) -> None:
    sc = Scenario.load("paper-aan-s2").with_overrides(
        {"controller.theta": 2.0, "trajectory.repeats": 1000}
    )
    p = prepare(sc, rig(buses, rate), duration=seconds)
    with tempfile.TemporaryDirectory() as d:
        s = Session(p, motors="sim", log=os.path.join(d, "soak.mcap"), status=None)
        cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        summary = s.run()
        cpu1, wall1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    cpu = (cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime) / (wall1 - wall0)
    print(f"\n{rate:g} Hz, {buses} bus(es), {summary.ticks} ticks:")
    for name, d in (
        ("period jitter", summary.period_us),
        ("wake-up", summary.wake_us),
        ("tick compute", summary.compute_us),
    ):
        print(f"  {name:14s} us: " + "  ".join(f"{k} {v:.0f}" for k, v in d.items()))
    print(
        f"  deadline misses {summary.misses} ({100 * summary.misses / summary.ticks:.3f} %), "
        f"late replies {summary.late_replies}, CPU {100 * cpu:.0f} % of one core, "
        f"stop: {summary.cause}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    soak(250.0, 1, args.seconds)
    soak(1000.0, 4, args.seconds)


if __name__ == "__main__":
    main()
