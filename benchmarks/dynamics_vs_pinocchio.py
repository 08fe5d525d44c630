"""Per-call time of aanexo's dynamics beside Pinocchio's, both called from Python, in one process.

Both load the same robot: the paper model, and Pinocchio builds it from aanexo's URDF export.
Each call is timed over many repetitions; the best of several rounds is reported (the least
disturbed by the rest of the machine).

    python benchmarks/dynamics_vs_pinocchio.py [--number 20000] [--repeat 7]
"""

from __future__ import annotations

import argparse
import platform
import timeit

import numpy as np
import pinocchio as pin

import aanexo


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=20000, help="calls per round")
    ap.add_argument("--repeat", type=int, default=7, help="rounds (the best is reported)")
    args = ap.parse_args()

    model = aanexo.Model.paper()
    pm = pin.buildModelFromXML(model.to_urdf_string())
    pd = pm.createData()
    q = np.array([0.3, -0.5, 0.8, 1.1])
    qd = np.array([0.4, -0.2, 0.7, -1.3])
    qdd = np.array([1.0, 0.5, -0.8, 2.0])
    tau = model.rnea(q, qd, qdd)

    def pin_terms():
        pin.crba(pm, pd, q)
        pin.computeCoriolisMatrix(pm, pd, q, qd)
        pin.computeGeneralizedGravity(pm, pd, q)

    cases = [
        ("rnea", lambda: model.rnea(q, qd, qdd), lambda: pin.rnea(pm, pd, q, qd, qdd)),
        ("mass_matrix", lambda: model.mass_matrix(q), lambda: pin.crba(pm, pd, q)),
        (
            "coriolis_matrix",
            lambda: model.coriolis_matrix(q, qd),
            lambda: pin.computeCoriolisMatrix(pm, pd, q, qd),
        ),
        ("gravity", lambda: model.gravity(q), lambda: pin.computeGeneralizedGravity(pm, pd, q)),
        (
            "forward_dynamics",
            lambda: model.forward_dynamics(q, qd, tau),
            lambda: pin.aba(pm, pd, q, qd, tau),
        ),
        ("controller_terms", lambda: model.controller_terms(q, qd), pin_terms),
        (
            "regressor",
            lambda: model.regressor(q, qd, qdd),
            lambda: pin.computeJointTorqueRegressor(pm, pd, q, qd, qdd),
        ),
    ]
    print(f"aanexo {aanexo.__version__} vs pinocchio {pin.__version__}, paper model (4 DOF)")
    print(f"python {platform.python_version()}, {platform.machine()}, {platform.processor()}")
    print(f"{'call':<18} {'aanexo µs':>10} {'pinocchio µs':>13} {'ratio pin/aanexo':>17}")
    for name, ours, theirs in cases:
        t_ours = min(timeit.repeat(ours, number=args.number, repeat=args.repeat)) / args.number
        t_pin = min(timeit.repeat(theirs, number=args.number, repeat=args.repeat)) / args.number
        print(f"{name:<18} {t_ours * 1e6:10.3f} {t_pin * 1e6:13.3f} {t_pin / t_ours:17.2f}")
    print("pinocchio's controller_terms = crba + computeCoriolisMatrix + computeGeneralizedGravity")
    # Identification stacks the regressor of many samples: ours in one call, Pinocchio's a loop.
    rng = np.random.default_rng(0)
    big_q, big_qd, big_qdd = rng.uniform(-2, 2, (3, 1000, 4))

    def pin_stack():
        return np.vstack(
            [
                pin.computeJointTorqueRegressor(pm, pd, *s)
                for s in zip(big_q, big_qd, big_qdd, strict=True)
            ]
        )

    rounds = max(1, args.number // 2000)
    t_ours = (
        min(
            timeit.repeat(
                lambda: model.regressor(big_q, big_qd, big_qdd), number=rounds, repeat=args.repeat
            )
        )
        / rounds
    )
    t_pin = min(timeit.repeat(pin_stack, number=rounds, repeat=args.repeat)) / rounds
    ms = f"{t_ours * 1e3:9.3f}ms {t_pin * 1e3:12.3f}ms"
    print(f"{'regressor × 1000':<18} {ms} {t_pin / t_ours:17.2f}")


if __name__ == "__main__":
    main()
