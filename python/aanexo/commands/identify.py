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
regularised toward the prior. A base parameter the data do not determine (a joint that did not
move) keeps the prior's value; a fit that predicts its own data worse than the prior on any
joint is refused (exit status 2, nothing written). Writes DIR/model.toml (use it with --set
model.controller=...), DIR/identification.json and DIR/report.md with figures; a DIR that is
not empty is refused without --force (docs/identification.md)."""


def _delay(value: str):
    if value in ("auto", "estimate"):
        return value
    try:
        return float(value) / 1000.0
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected auto, estimate or a number of milliseconds, got '{value}'"
        ) from None


#: What ``aanexo identify`` writes in its folder (``--force`` replaces these, and only these).
OUTPUTS = ("model.toml", "identification.json", "report.md")


def _check_out(out: Path, force: bool) -> None:
    """An output folder that holds anything is not written into without ``--force``."""
    if out.exists() and not out.is_dir():
        raise _error(f"--out {out}: is a file, expected a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise _error(
            f"--out {out}: the folder exists and is not empty (a previous identification?); "
            "give another folder, or --force to replace its model.toml, identification.json, "
            "report.md and figures"
        )


def _error(message: str):
    from aanexo.identify.errors import IdentifyError

    return IdentifyError(message)


def _clear(out: Path) -> None:
    """Remove what an earlier run wrote (``--force``), so no stale figure stays beside the new
    report."""
    for name in OUTPUTS:
        (out / name).unlink(missing_ok=True)
    figs = out / "figures"
    if figs.is_dir():
        for f in figs.glob("*.png"):
            f.unlink()


def _load_checked(paths, prior, model_ref, rig, torque, say, what):
    from aanexo.identify.data import load_all

    recs = load_all(paths, rig=rig, torque=torque)
    for r in recs:
        if r.n != prior.dof:
            raise _error(f"{r.source}: {r.n} joints, the model {model_ref} {prior.dof}")
        say(
            f"{what}{r.source}: {r.duration_s:.1f} s at {r.rate_hz:g} Hz in {len(r.segments)} "
            f"stretch(es); torque: {r.torque}"
        )
        for note in r.notes:
            print(f"aanexo: warning: {r.source}: {note}", file=sys.stderr)
    return recs


def _identify(args: argparse.Namespace) -> int:
    from aanexo.identify import output
    from aanexo.identify.data import Preprocessing
    from aanexo.identify.identification import WorseThanPrior, identify
    from aanexo.model import load_model

    # Every input is checked before any work: the folder, the model, the rig, every file.
    out = Path(args.out)
    _check_out(out, args.force)
    say = (lambda _s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    for p in [*args.data, *args.validate]:
        if not Path(p).exists():
            raise _error(f"{p}: no such file or folder")
    prior = load_model(args.model)
    rig = None
    if args.rig is not None:
        from aanexo.runtime.rig import Rig

        rig = Rig.load(args.rig)
    opt = Preprocessing(
        cutoff_hz=args.cutoff,
        order=args.order,
        decimate=args.decimate,
        min_speed=args.min_speed,
    )
    opt.check()
    recs = _load_checked(args.data, prior, args.model, rig, args.torque, say, "")
    vrecs = []
    if args.validate:
        vrecs = _load_checked(args.validate, prior, args.model, rig, args.torque, say,
                              "validation: ")  # fmt: skip
    try:
        ident = identify(
            recs,
            prior,
            preprocessing=opt,
            delay=args.delay_ms,
            regularization=args.regularization,
            progress=say,
        )
    except WorseThanPrior as e:
        raise _error(e.line(str(args.model), str(out))) from None
    validate = ident.prepare(vrecs) if vrecs else None
    say("writing the report ...")
    if out.is_dir() and args.force:
        _clear(out)
    table = output.write(
        ident,
        out,
        validate=validate,
        model_source=str(args.model),
        figures=not args.no_plots,
        validate_recordings=vrecs,
    )
    said = {f"{r.source}: {x}" for r in [*recs, *vrecs] for x in r.notes}  # at loading
    for note in [*ident.notes, *table["validate_notes"]]:
        if note not in said:
            print(f"aanexo: warning: {note}", file=sys.stderr)
    which = "validate" if validate is not None else "fit"
    err = table["residual_rms"][which]
    per_joint = ", ".join(
        f"{j + 1} {output.error_text(err, j, 'identified')} "
        f"(prior {output.error_text(err, j, 'prior')})"
        for j in range(prior.dof)
    )
    rank = table["rank"]
    kept = "" if rank["data"] == rank["structural"] else ", the others the prior's"
    print(
        f"identified {prior.dof} bodies and joints ({rank['data']} of {rank['structural']} "
        f"base parameters determined{kept}); RMS torque error on the "
        f"{'validation' if validate is not None else 'fitting'} data per joint: {per_joint}; "
        f"wrote {out}/model.toml, identification.json, report.md"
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
    import math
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
    if not (period > 0):
        raise IdentifyError(f"--period {args.period:g}: must be at least one tick (1/{rate:g} s)")
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise IdentifyError(f"--duration {args.duration:g}: must be > 0 s")
    # What is designed is what is said: whole periods, at least a ramp up, one steady period
    # and a ramp down.
    periods, rounded = excite.periods_for(args.duration, period)
    if rounded:
        print(f"aanexo: warning: {rounded}", file=sys.stderr)
    say(
        f"designing {periods * period:g} s of excitation ({periods} periods of {period:g} s, "
        f"{args.harmonics} harmonics) ..."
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
        if note != rounded:  # said above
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
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an --out folder that is not empty (replacing model.toml, "
        "identification.json, report.md and figures/*.png); without it such a folder is refused",
    )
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
