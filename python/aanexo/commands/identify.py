"""``aanexo identify`` and ``aanexo excite``: identification of the arm in the exoskeleton."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

IDENTIFY_DESCRIPTION = """\
Identify the arm in the exoskeleton: every body's inertial parameters and each joint's viscous
and Coulomb friction and armature, from session logs (.mcap: q from the logged angles, torque
from the replied currents x the rig's kt) or runs of aanexo simulate --out (a folder or a
NAME.npz), starting from MODEL (the prior). Zero-phase low-pass, differentiation, alignment of
the torque, weighted least squares on the base parameters, then a physically consistent fit
regularised toward the prior. Writes DIR/model.toml (use it with --set model.controller=...),
DIR/identification.json and DIR/report.md with figures (docs/identification.md)."""


def _delay(value: str):
    if value in ("auto", "estimate"):
        return value
    try:
        return float(value) / 1000.0
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected auto, estimate or a number of milliseconds, got '{value}'"
        ) from None


def _identify(args: argparse.Namespace) -> int:
    from aanexo.identify import output
    from aanexo.identify.data import Preprocessing, load_all
    from aanexo.identify.errors import IdentifyError
    from aanexo.identify.identification import identify
    from aanexo.model import load_model

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise IdentifyError(f"--out {out}: is a file, expected a folder")
    say = (lambda _s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    prior = load_model(args.model)
    rig = None
    if args.rig is not None:
        from aanexo.runtime.rig import Rig

        rig = Rig.load(args.rig)
    recs = load_all(args.data, rig=rig, torque=args.torque)
    for r in recs:
        if r.n != prior.dof:
            raise IdentifyError(f"{r.source}: {r.n} joints, the model {args.model} {prior.dof}")
        say(
            f"{r.source}: {r.duration_s:.1f} s at {r.rate_hz:g} Hz in {len(r.segments)} "
            f"stretch(es); torque: {r.torque}"
        )
        for note in r.notes:
            print(f"aanexo: warning: {r.source}: {note}", file=sys.stderr)
    opt = Preprocessing(
        cutoff_hz=args.cutoff,
        order=args.order,
        decimate=args.decimate,
        min_speed=args.min_speed,
    )
    ident = identify(
        recs,
        prior,
        preprocessing=opt,
        delay=args.delay_ms,
        regularization=args.regularization,
        progress=say,
    )
    validate = None
    if args.validate:
        vrecs = load_all(args.validate, rig=rig, torque=args.torque)
        for r in vrecs:
            if r.n != prior.dof:
                raise IdentifyError(f"{r.source}: {r.n} joints, the model {args.model} {prior.dof}")
        validate = ident.prepare(vrecs)
    say("writing the report ...")
    table = output.write(
        ident, out, validate=validate, model_source=str(args.model), figures=not args.no_plots
    )
    for note in ident.notes:
        print(f"aanexo: warning: {note}", file=sys.stderr)
    which = "validate" if validate is not None else "fit"
    err = table["residual_rms"][which]
    pct = [
        f"{100 * e / t:.1f}" if t > 0 else "-"
        for e, t in zip(err["identified"], err["torque_rms"], strict=True)
    ]
    pct_prior = [
        f"{100 * e / t:.1f}" if t > 0 else "-"
        for e, t in zip(err["prior"], err["torque_rms"], strict=True)
    ]
    print(
        f"identified {prior.dof} bodies and joints; RMS torque error on the "
        f"{'validation' if validate is not None else 'fitting'} data per joint "
        f"{', '.join(pct)} % (prior {', '.join(pct_prior)} %); wrote {out}/model.toml, "
        "identification.json, report.md"
    )
    return 0


EXCITE_DESCRIPTION = """\
Design an excitation for identification: a finite Fourier series per joint (Swevers et al.
1997) whose amplitude rises over the first period and falls over the last (at rest at both
ends), its coefficients and offsets optimised for the condition number of MODEL's base regressor
within the position, velocity and acceleration limits (the subject's where given, inside the
rig's soft limits) and the torque limits with a margin (MODEL knows the exoskeleton, not the
person, whose arm can triple the gravity torque: the prior's torque times --load-factor stays
within --torque-fraction of each limit). Writes a scenario (the paper's sliding mode at a damped
theta, no assistance, no sEMG) with [trajectory] kind = "fourier" (docs/identification.md)."""


def _excite(args: argparse.Namespace) -> int:
    import os

    from aanexo.identify import excite
    from aanexo.identify.errors import IdentifyError
    from aanexo.model import BUNDLED, load_model
    from aanexo.runtime.rig import RUNTIME_DEFAULTS, Rig
    from aanexo.runtime.subject import Subject

    out = Path(args.out)
    if out.suffix.lower() != ".toml":
        raise IdentifyError(f"--out {out}: expected a .toml scenario file")
    if out.is_dir():
        raise IdentifyError(f"--out {out}: is a folder, expected a .toml scenario file")
    say = (lambda _s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    model = load_model(args.model)
    rig = Rig.load(args.rig) if args.rig else None
    subject = Subject.load(args.subject) if args.subject else None
    if rig is not None:
        rig.check_model(model.dof)
    rt = rig.runtime if rig is not None else RUNTIME_DEFAULTS
    rate = float(rt["rate_hz"])
    # A period of whole ticks at the runtime's rate.
    period = round(args.period * rate) / rate
    limits = excite.limits_for(
        model,
        subject=subject,
        rig=rig,
        max_speed=args.max_speed,
        max_acceleration=args.max_accel,
    )
    say(
        f"designing {args.duration:g} s of excitation ({args.harmonics} harmonics of "
        f"{period:g} s) ..."
    )
    d = excite.design(
        model,
        limits=limits,
        period_s=period,
        duration=args.duration,
        harmonics=args.harmonics,
        load_factor=args.load_factor,
        torque_fraction=args.torque_fraction,
        seed=args.seed,
        max_iter=args.max_iter,
        progress=say,
    )
    for note in d.notes:
        print(f"aanexo: warning: {note}", file=sys.stderr)
    if str(args.model) in BUNDLED:
        ref = str(args.model)
    else:
        ref = os.path.relpath(Path(args.model).resolve(), out.resolve().parent)
    text = excite.scenario_text(
        d,
        model,
        ref,
        rate_hz=rate,
        runtime_rate_hz=rate,
        bandwidth_hz=float(rt["velocity_bandwidth_hz"]),
        name=out.stem,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    print(
        f"wrote {out}: {d.fourier.duration:g} s, condition number {d.condition:.4g} (start "
        f"{d.start_condition:.4g}); per joint max speed {', '.join(f'{v:.2f}' for v in d.speed)} "
        f"rad/s, prior torque {', '.join(f'{v:.2f}' for v in d.torque)} N·m"
    )
    return 0


def register(sub) -> None:
    _register_excite(sub)
    p = sub.add_parser(
        "identify",
        help="identify the arm in the exoskeleton (inertia, friction) from logs or runs",
        description=IDENTIFY_DESCRIPTION,
    )
    p.add_argument(
        "data", nargs="+", metavar="LOG_OR_RUN", help="session logs (.mcap), runs (.npz, folders)"
    )
    p.add_argument(
        "--model", required=True, metavar="MODEL", help="the prior model (.toml, .urdf, paper)"
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    p.add_argument(
        "--validate",
        nargs="+",
        action="extend",
        default=[],
        metavar="LOG_OR_RUN",
        help="held-out data: predicted by the prior and the identified model, not fitted",
    )
    p.add_argument(
        "--rig", metavar="RIG.toml", help="the rig (kt per motor), for logs (default: the log's)"
    )
    p.add_argument(
        "--torque",
        choices=("measured", "sent", "command"),
        default="measured",
        help="a log's torque: the replied currents (default), the currents sent, or the "
        "controller's torque",
    )
    p.add_argument(
        "--cutoff", type=float, default=10.0, metavar="HZ", help="low-pass cutoff (default: 10)"
    )
    p.add_argument("--order", type=int, default=4, help="Butterworth order (default: 4)")
    p.add_argument(
        "--decimate", type=int, metavar="K", help="keep every K-th sample (default: to ~5x cutoff)"
    )
    p.add_argument(
        "--min-speed",
        type=float,
        default=0.05,
        metavar="RAD_S",
        help="a joint's samples slower than this are not fitted (default: 0.05)",
    )
    p.add_argument(
        "--delay-ms",
        type=_delay,
        default="auto",
        metavar="MS",
        help="the torque's lag behind its logged sample: a number, 'estimate', or 'auto' (a "
        "simulation's half tick, else estimated; default)",
    )
    p.add_argument(
        "--regularization",
        type=float,
        default=1e-4,
        metavar="G",
        help="the pull toward the prior (default: 1e-4)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_identify)


def _register_excite(sub) -> None:
    p = sub.add_parser(
        "excite",
        help="design an excitation for identification (a Fourier trajectory scenario)",
        description=EXCITE_DESCRIPTION,
    )
    p.add_argument("model", metavar="MODEL", help="the prior model (.toml, .urdf, paper)")
    p.add_argument("--out", required=True, metavar="EXCITE.toml", help="the scenario to write")
    p.add_argument("--rig", metavar="RIG.toml", help="the rig: its rate, soft margin, motors")
    p.add_argument("--subject", metavar="SUBJECT.toml", help="the person's own limits")
    p.add_argument(
        "--duration", type=float, default=60.0, metavar="S", help="seconds (default: 60)"
    )
    p.add_argument("--seed", type=int, default=0, help="the optimiser's random start")
    p.add_argument(
        "--period", type=float, default=10.0, metavar="S", help="the period, s (default: 10)"
    )
    p.add_argument(
        "--harmonics", type=int, default=5, metavar="L", help="harmonics per joint (default: 5)"
    )
    p.add_argument(
        "--load-factor",
        type=float,
        default=3.0,
        metavar="F",
        help="the person's arm may multiply the prior's torque by this (default: 3)",
    )
    p.add_argument(
        "--torque-fraction",
        type=float,
        default=0.6,
        metavar="X",
        help="of each joint's torque limit the excitation may use (default: 0.6)",
    )
    p.add_argument(
        "--max-speed", type=float, default=1.5, metavar="RAD_S", help="default: 1.5 rad/s"
    )
    p.add_argument(
        "--max-accel", type=float, default=5.0, metavar="RAD_S2", help="default: 5 rad/s²"
    )
    p.add_argument("--max-iter", type=int, default=100, help="optimiser iterations (default: 100)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_excite)
