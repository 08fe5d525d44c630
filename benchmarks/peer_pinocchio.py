"""The paper-smc closed loop (Section 5.1, 90 s) written the way a careful researcher would in
Python with Pinocchio — same 1 kHz sliding-mode law, same RK4 plant — timed beside
``aanexo.simulate`` on the same scenario, in one process. Prints both wall times, the ratio and
the largest difference between the two runs' joint angles and torques.

    python benchmarks/peer_pinocchio.py [--duration 90] [--repeat 6]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

import aanexo
from aanexo import assemble, sim
from aanexo.scenario import Scenario


def peer(sc: Scenario, ctrl_model: aanexo.Model, plant_model: aanexo.Model):
    """The loop in plain Python + Pinocchio."""
    pc = pin.buildModelFromXML(ctrl_model.to_urdf_string())
    dc = pc.createData()
    pp = pin.buildModelFromXML(plant_model.to_urdf_string())
    dp = pp.createData()
    c = sc.raw["controller"]
    n = pc.nv
    lam = np.full(n, 15.0)
    eta = np.asarray(c["eta"], float)
    theta = float(c["theta"])
    rho = float(c["rho"])
    dbound = np.asarray(c["disturbance_bound"], float)
    limits = ctrl_model.effort_limits
    dt = 1.0 / c["rate_hz"]
    steps = int(round(sc.duration / dt))
    traj = aanexo.Trajectory.paper()
    q_d_all, qd_d_all, qdd_d_all = traj.sample(np.arange(steps) * dt)

    def disturbance(t):
        d = np.zeros(n)
        d[3] = 0.5 * np.sin(2 * np.pi * t / 2.0)
        return d

    def accel(t, q, qd, tau):
        return pin.aba(pp, dp, q, qd, tau + disturbance(t))

    q = q_d_all[0].copy()
    qd = np.zeros(n)
    qs, taus = np.empty((steps, n)), np.empty((steps, n))
    for k in range(steps):
        t = k * dt
        q_d, qd_d, qdd_d = q_d_all[k], qd_d_all[k], qdd_d_all[k]
        e, ed = q - q_d, qd - qd_d
        phi = ed + lam * e
        qr_d = qd_d - lam * e
        qr_dd = qdd_d - lam * ed
        M = pin.crba(pc, dc, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(pc, dc, q, qd)
        g = pin.computeGeneralizedGravity(pc, dc, q)
        a, b = M @ qr_dd, C @ qr_d
        K = rho * (np.abs(a) + np.abs(b) + np.abs(g)) + dbound + eta
        tau = np.clip(a + b + g - K * np.clip(phi / theta, -1, 1), -limits, limits)
        qs[k], taus[k] = q, tau
        k1v = accel(t, q, qd, tau)
        k1q = qd
        k2q = qd + 0.5 * dt * k1v
        k2v = accel(t + 0.5 * dt, q + 0.5 * dt * k1q, k2q, tau)
        k3q = qd + 0.5 * dt * k2v
        k3v = accel(t + 0.5 * dt, q + 0.5 * dt * k2q, k3q, tau)
        k4q = qd + dt * k3v
        k4v = accel(t + dt, q + dt * k3q, k4q, tau)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return qs, taus


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=90.0)
    ap.add_argument(
        "--repeat", type=int, default=6, help="runs of aanexo (a third as many peer runs)"
    )
    args = ap.parse_args()
    sc = Scenario.load("paper-smc")
    sc.raw["scenario"]["duration"] = args.duration
    ctrl_model = aanexo.Model.paper()
    plant_model = assemble.plant_model(sc, ctrl_model)

    sim.simulate(sc)  # warm-up (imports, first-call costs)
    ours_times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        ours = sim.simulate(sc)
        ours_times.append(time.perf_counter() - t0)
    peer_times = []
    for _ in range(max(1, args.repeat // 3)):
        t0 = time.perf_counter()
        q_peer, tau_peer = peer(sc, ctrl_model, plant_model)
        peer_times.append(time.perf_counter() - t0)
    t_ours, t_peer = min(ours_times), min(peer_times)
    print(
        f"paper-smc, {args.duration:g} s at 1 kHz, RK4: aanexo {aanexo.__version__} vs "
        f"Python + pinocchio {pin.__version__}"
    )
    print(
        f"aanexo.simulate   {t_ours:8.3f} s wall (best of {len(ours_times)}; "
        f"median {sorted(ours_times)[len(ours_times) // 2]:.3f} s)"
    )
    print(f"python+pinocchio  {t_peer:8.3f} s wall (best of {len(peer_times)})")
    print(f"ratio             {t_peer / t_ours:8.1f} x (best against best)")
    print(f"max |q difference|   {np.abs(ours.q - q_peer).max():.2e} rad")
    print(f"max |tau difference| {np.abs(ours.tau - tau_peer).max():.2e} N·m")


if __name__ == "__main__":
    main()
