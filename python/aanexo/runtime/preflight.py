"""The limb's preflight: what the limb will meet on this trajectory, checked before anything is
sent — the soft and velocity limits, torque limits that can carry its weight, a controlled stop
whose law is stable at the rate, and a rest pose where the limb rests."""

from __future__ import annotations

import numpy as np

from aanexo.runtime import stability
from aanexo.runtime.rig import RigError
from aanexo.scenario import ScenarioError

#: A rest pose where gravity still pulls a joint with more than this (N*m) is not a rest: the
#: limb would fall from it when the torque ramps out.
REST_GRAVITY_NM = 0.2


def check_limb(sc, rig, model, limits, safety, runtime, qs, qds, rate, bandwidth) -> list[str]:
    """What the limb will meet, checked before anything is sent: the trajectory inside the
    soft limits and within the velocity limits (the model's and the subject's), the torque
    limits able to carry the limb's weight along it, the controlled stop's law stable at the
    rate, and a rest pose where the limb rests. Raises a one-line error; returns warnings."""
    margin = safety["soft_margin"]
    fine = int(rig.runtime["fine_every"])
    for j, (lo, hi, vel, _) in enumerate(limits):
        q, v = qs[:, j], np.abs(qds[:, j])
        if q.min() < lo + margin or q.max() > hi - margin:
            raise ScenarioError(
                f"{sc.name}: trajectory: joint {j + 1} goes to "
                f"{np.rad2deg(q.min() if q.min() < lo + margin else q.max()):.1f} deg, outside "
                f"its soft limits {np.rad2deg(lo + margin):.1f}..{np.rad2deg(hi - margin):.1f} "
                "deg (the limits less soft_margin_deg)"
            )
        if v.max() > vel:
            raise ScenarioError(
                f"{sc.name}: trajectory: joint {j + 1} moves at up to {np.rad2deg(v.max()):.0f} "
                f"deg/s, faster than its velocity limit {np.rad2deg(vel):.0f} deg/s"
            )
    caps = runtime.torque_limits
    for j in range(model.dof):
        need = max(abs(model.gravity(q)[j]) for q in qs[:: max(1, len(qs) // 200)])
        if need > caps[j]:
            raise RigError(
                f"{sc.name}: joint {j + 1} needs up to {need:.2f} N*m to carry the limb's weight "
                f"on this trajectory, more than its torque limit {caps[j]:.2f} N*m (the model's, "
                "the motor's and the subject's): the arm could not be held"
            )
    rest = np.asarray(runtime.rest_pose)
    poses = [*qs[:: max(1, len(qs) // 50)], rest]
    bad = stability.stop_law_check(
        model, safety["hold_kp"], safety["hold_kd"], poses, rate, bandwidth, fine
    )
    if bad:
        j, radius, zeta = bad[0]
        state = "unstable" if radius >= 1 else f"damped only {zeta:.2f}"
        # The smallest damping that passes at this stiffness (a heavier limb needs more).
        kds = np.arange(np.ceil(safety["hold_kd"] * 2) / 2 + 0.5, 50.01, 0.5)
        fix = next(
            (
                kd
                for kd in kds
                if not stability.stop_law_check(
                    model, safety["hold_kp"], kd, poses, rate, bandwidth, fine
                )
            ),
            None,
        )
        hint = f"; hold_kd = {fix:g} passes" if fix is not None else ""
        raise RigError(
            f"{rig.source}: safety.hold_kp = {safety['hold_kp']:g}, hold_kd = "
            f"{safety['hold_kd']:g}: the controlled stop's law is {state} at {rate:g} Hz on "
            f"joint {j} (needs a damping ratio of {stability.MIN_DAMPING}): the stop would drop "
            f"the limb{hint}"
        )
    load = np.abs(model.gravity(rest))
    heavy = [j for j in range(model.dof) if load[j] > REST_GRAVITY_NM]
    if not heavy:
        return []
    where = ", ".join(f"joint {j + 1} {load[j]:.2f} N*m" for j in heavy)
    pose = " ".join(f"{np.rad2deg(x):.1f}" for x in rest)
    if rig.safety.get("rest_pose_deg") is None:
        raise RigError(
            f"{rig.source}: safety.rest_pose_deg: the default rest pose [{pose}] deg (the zero "
            f"pose moved inside the limits) still carries weight ({where}): the limb would fall "
            "from it when the torque ramps out; give a rest pose where it is supported"
        )
    return [
        f"the rest pose [{pose}] deg carries weight ({where}): the limb must be supported there "
        "(a table, a sling) before the torque ramps out"
    ]
