"""The real-time loop on this machine: sessions of ``paper-aan-s2`` (θ = 2.0) on simulated RMD-X8
motors, at the default rate (250 Hz, one bus) and at 1 kHz (one motor a bus, four buses).

The simulated motors run either in the session's own process on python-can's ``virtual`` bus
(``aanexo run --motors sim``), or in a second process (``aanexo motors simulate``) on
``udp_multicast`` buses with ``hop_limit = 0`` (nothing leaves this machine), as real motors would
answer from outside the process. The default rate runs again with the Foxglove live view on
(``--live``, 50 Hz), without and with a client watching (a Foxglove client in a process of its
own), and once with a busy ``nice -n 19`` process beside it and no live view: the control that
tells the live view's own cost from what any load does to this machine.

Reports period jitter, wake-up latency and the loop's Python-side time per tick
(p50/p99/p99.9/max), deadline misses, late replies, the session process's CPU use (loop, log
writer and, in-process, the motors' threads), and the CPU time the hypervisor reports as stolen.

Run: ``python benchmarks/runtime_soak.py [--seconds 60] [--live-cost]``. Results go in
benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import random
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time

from aanexo._files import dump_toml
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig
from aanexo.runtime.session import Session
from aanexo.scenario import Scenario


def rig_text(buses: int, rate: float, interface: str) -> str:
    base = random.randint(20000, 40000)
    if interface == "virtual":
        tables = [{"interface": "virtual", "channel": f"soak{k}"} for k in range(buses)]
    else:
        tables = [
            {
                "interface": "udp_multicast",
                "channel": f"239.74.163.{10 + k}",
                "options": {"hop_limit": 0, "port": base + k},
            }
            for k in range(buses)
        ]
    motors = [
        {"joint": j, "can_id": j, "model": "rmd-x8-v2", "bus": 1 + (j - 1) % buses}
        for j in range(1, 5)
    ]
    return dump_toml({"buses": tables, "motors": motors, "runtime": {"rate_hz": rate}})


def steal_ticks() -> int:
    """The machine's stolen CPU time so far (USER_HZ ticks, from /proc/stat): time the
    hypervisor ran something else while this VM's CPUs wanted to run."""
    with open("/proc/stat") as f:
        return int(f.readline().split()[8])


def watcher(session: Session, seconds: float) -> threading.Thread:
    """A Foxglove client in a process of its own (as the app would be), subscribed to /tick
    once the session's live view is up."""

    def run() -> None:
        while session.live is None:
            time.sleep(0.05)
        code = f"from aanexo.runtime.live import watch; watch({session.live.port}, 0, {seconds})"
        subprocess.run([sys.executable, "-c", code], check=False, stderr=subprocess.DEVNULL)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def soak(
    rate: float,
    buses: int,
    seconds: float,
    interface: str,
    live: bool = False,
    client: bool = False,
    hog: bool = False,
) -> None:
    sc = Scenario.load("paper-aan-s2").with_overrides(
        {"controller.theta": 2.0, "trajectory.repeats": 1000}
    )
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "rig.toml")
        with open(path, "w") as f:
            f.write(rig_text(buses, rate, interface))
        p = prepare(sc, Rig.load(path), duration=seconds)
        motors = None
        if interface != "virtual":
            motors = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "aanexo.cli",
                    "motors",
                    "simulate",
                    path,
                    "--scenario",
                    "paper-aan-s2",
                    "--duration",
                    str(seconds + 30),
                ],
                stdout=subprocess.DEVNULL,
                stdin=subprocess.DEVNULL,
            )
            time.sleep(3.0)
        try:
            s = Session(
                p,
                motors="sim" if motors is None else "can",
                log=os.path.join(d, "soak.mcap"),
                status=None,
                live=0 if live else None,
            )
            if client:
                watcher(s, seconds)
            if hog:  # an ordinary process at the lowest priority, busy for the whole run
                hogs = [
                    subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", "while 1: pass"])
                ]
            cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
            steal0 = steal_ticks()
            summary = s.run()
            cpu1, wall1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
            steal = (steal_ticks() - steal0) / os.sysconf("SC_CLK_TCK")
            for h in hogs if hog else []:
                h.kill()
                h.wait()
        finally:
            if motors is not None:
                motors.send_signal(signal.SIGINT)
                motors.wait(timeout=10)
    cpu = (cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime) / (wall1 - wall0)
    where = "in-process, virtual" if motors is None else "another process, udp_multicast"
    where += ", with the live view" if live else ""
    where += " and a client watching" if client else ""
    where += ", a nice-19 CPU hog running" if hog else ""
    print(f"\n{rate:g} Hz, {buses} bus(es), motors {where}: {summary.ticks} ticks")
    for name, d in (
        ("period jitter", summary.period_us),
        ("wake-up", summary.wake_us),
        ("loop per tick", summary.compute_us),
    ):
        print(f"  {name:14s} us: " + "  ".join(f"{k} {v:.0f}" for k, v in d.items()))
    print(
        f"  deadline misses {summary.misses} ({100 * summary.misses / summary.ticks:.3f} %), "
        f"late replies {summary.late_replies}, CPU {100 * cpu:.0f} % of one core, "
        f"stolen by the hypervisor {steal:.2f} CPU-s, stop: {summary.cause}",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument(
        "--live-cost",
        action="store_true",
        help="only the 250 Hz in-process runs, without and with the live view",
    )
    args = ap.parse_args()
    soak(250.0, 1, args.seconds, "virtual")
    soak(250.0, 1, args.seconds, "virtual", live=True)
    soak(250.0, 1, args.seconds, "virtual", live=True, client=True)
    soak(250.0, 1, args.seconds, "virtual", hog=True)
    if args.live_cost:
        return
    soak(250.0, 1, args.seconds, "udp_multicast")
    soak(1000.0, 4, args.seconds, "udp_multicast")
    soak(1000.0, 4, args.seconds, "virtual")


if __name__ == "__main__":
    main()
