"""Identification end to end on simulated RMD-X8 motors: the workflow of docs/identification.md
on a plant that is not the prior, with the numbers issue 17 asks for.

1. The "true" arm: the paper's exoskeleton made physical (Table 2's inertias + 0.004 kg·m² on the
   diagonal), a person's upper arm (2 kg) and forearm with hand (1.5 kg), viscous and Coulomb
   friction and armature on every joint. The simulated motors add their own 0.05 N·m·s/rad.
2. ``aanexo excite paper`` designs a 60 s excitation; it runs on the simulated motors at 250 Hz
   in lock-step (the runtime's ticks, frames, current rounding and reply delay), the torque taken
   from the replied currents × kt, as from a session log.
3. ``identify`` fits the model from the prior (the paper's).
4. A held-out run (the paper's elbow trajectory, on the same motors) is predicted by the prior and
   the identified model; the paper's sliding mode (1 kHz, θ = 0.5) tracks on the true arm with
   either as its model; the momentum observer reads the person's torque with either.

    python benchmarks/identification.py [--out DIR] [--seed N]
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

import aanexo
from aanexo.cli import main as cli
from aanexo.identify import fit, identify
from aanexo.identify.data import from_ticks
from aanexo.identify.example import example_arm
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig

SIM_MOTOR_VISCOUS = 0.05  # the simulated motors' own friction (hw/sim_motor.rs)


def on_sim_motors(sc: aanexo.Scenario, rig: Rig, name: str):
    cols = lockstep(prepare(sc, rig))
    kt = np.array([m.kt for m in sorted(rig.motors, key=lambda m: m.joint)])
    return from_ticks(cols, name, kt=kt, kt_from=rig.source)


def rel_rms(pred: np.ndarray, meas: np.ndarray) -> np.ndarray:
    return np.sqrt(((pred - meas) ** 2).mean(0)) / np.sqrt((meas**2).mean(0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/identification", metavar="DIR")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    truth = example_arm()
    truth.to_toml(out / "true_arm.toml")
    rig = Rig.load("paper-x8")
    plant = {"model.plant": str(out / "true_arm.toml"), "model.uncertainty": "none"}

    excite_path = out / "excite.toml"
    cli(
        ["excite", "paper", "--out", str(excite_path), "--duration", "60", "--seed", str(args.seed)]
    )
    fitting = on_sim_motors(aanexo.Scenario.load(excite_path).with_overrides(plant), rig, "excite")
    # Held out: the paper's elbow motion, without its 0.5 N·m test disturbance (a torque no model
    # of the arm explains: the observer's business, not the identification's).
    held_sc = aanexo.Scenario.load("paper-smc").with_overrides(
        {**plant, "controller.theta": 2.0, "disturbance.0.amplitude": 0.0}
    )
    held = on_sim_motors(held_sc, rig, "paper elbow (held out)")

    ident = identify([fitting], aanexo.Model.paper(), progress=print)
    ident.model.to_toml(out / "model.toml")
    samples = ident.prepare([held])
    moving = np.sqrt((samples.qd**2).mean(0)) > 0.05
    err = {w: rel_rms(ident.predict(w, samples), samples.tau) for w in ("prior", "identified")}
    # The same where the joint moves (|q̇| above the fit's threshold: at rest Coulomb friction
    # holds any torque below fc, which no model predicts).
    err_moving = {}
    for w in ("prior", "identified"):
        e = np.where(samples.use, ident.predict(w, samples) - samples.tau, np.nan)
        m = np.where(samples.use, samples.tau, np.nan)
        with warnings.catch_warnings():  # a joint that never moves: NaN, no samples
            warnings.simplefilter("ignore", RuntimeWarning)
            err_moving[w] = (np.sqrt(np.nanmean(e**2, 0)) / np.sqrt(np.nanmean(m**2, 0))).tolist()
    got = ident.model.joint_parameters().reshape(-1, 3)
    want = truth.joint_parameters().reshape(-1, 3)
    want[:, 0] += SIM_MOTOR_VISCOUS
    friction_err = (got[:, :2] - want[:, :2]) / want[:, :2]
    physical = [fit.is_physical(ident.phi[10 * i : 10 * i + 10]) for i in range(truth.dof)]

    # The paper's sliding mode on the true arm, with the prior or the identified model.
    tracking = {}
    for which, model in (("prior", "paper"), ("identified", str(out / "model.toml"))):
        sc = aanexo.Scenario.load("paper-smc").with_overrides({**plant, "model.controller": model})
        r = aanexo.simulate(sc)
        tracking[which] = {
            "error_max_abs": float(np.abs(r.e).max()),
            "chattering_index": r.metrics["chattering_index"],
        }
    # The observer on the person's torque (shoulder-elbow-s1 on the true arm, its limbs off).
    observer = {}
    for which, model in (
        ("true", str(out / "true_arm.toml")),
        ("identified", str(out / "model.toml")),
    ):
        sc = aanexo.Scenario.load("shoulder-elbow-s1").with_overrides(
            {**plant, "model.controller": model, "human.limbs": [], "disturbance.0.amplitude": 0.0}
        )
        observer[which] = aanexo.simulate(sc).metrics["observer_error"]

    summary = {
        "condition_number": float(ident.ls.condition),
        "moving_joints": (np.flatnonzero(moving) + 1).tolist(),
        "held_out_rel_rms": {k: v.tolist() for k, v in err.items()},
        "held_out_rel_rms_moving": err_moving,
        "friction_rel_error": {
            "viscous": friction_err[:, 0].tolist(),
            "coulomb": friction_err[:, 1].tolist(),
        },
        "physical_bodies": physical,
        "tracking": tracking,
        "observer_error": observer,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
