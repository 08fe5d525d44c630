"""What ``aanexo identify`` writes: ``model.toml``, ``identification.json`` and ``report.md``
with its figures."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from aanexo.identify import fit as fitmod
from aanexo.identify import identification as idmod
from aanexo.identify.data import Samples
from aanexo.identify.identification import Identification

MODELS = ("prior", "identified")
#: A relative error (percent of the torque's RMS) is given only for a joint whose torque RMS is
#: at least this fraction of its torque limit: a joint that carries (almost) no torque, or a log
#: without motion, would give 1e15 % of nothing. Below it the error is given in N·m only.
RELATIVE_FLOOR_OF_LIMIT = 0.01
DELAY_MODES = {
    "known": "the recordings' own: a simulation's zero-order hold, half a tick",
    "estimated": "estimated from the data: the smallest least-squares residual",
    "given": "given",
}
#: At most this many figures per kind of data (fitting, validation).
MAX_FIGURES = 4


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x**2, axis=0)) if len(x) else np.full(x.shape[1], np.nan)


def errors(ident: Identification, samples: Samples) -> dict:
    """Per joint, on every sample of ``samples``: the torque's RMS, each model's RMS error, and
    whether the joint moved (:data:`~aanexo.identify.identification.MIN_JOINT_SAMPLES` samples
    or more faster than the minimum speed); ``relative`` says per
    joint whether a percentage means anything (:data:`RELATIVE_FLOOR_OF_LIMIT`)."""
    tr = rms(samples.tau)
    out = {"torque_rms": tr.tolist()}
    for which in (*MODELS, "wls"):
        out[which] = rms(ident.predict(which, samples) - samples.tau).tolist()
    # (as the fit counts it: a joint with a handful of fast samples does not move)
    out["moving"] = (samples.use.sum(axis=0) >= idmod.MIN_JOINT_SAMPLES).tolist()
    out["relative"] = (tr >= RELATIVE_FLOOR_OF_LIMIT * ident.prior.effort_limits).tolist()
    return out


def error_text(err: dict, j: int, which: str) -> str:
    """One joint's RMS error, as a percentage of its torque RMS where that means something,
    else in N·m."""
    e, tr = err[which][j], err["torque_rms"][j]
    if err["relative"][j] and tr > 0:
        return f"{100 * e / tr:.1f} %"
    return f"{e:.3g} N·m"


def _finite(x):
    """JSON has no infinity: None for it (and NaN)."""
    if isinstance(x, list | tuple | np.ndarray):
        return [_finite(v) for v in x]
    v = float(x)
    return v if math.isfinite(v) else None


def summary(ident: Identification, validate: Samples | None, model_source: str) -> dict:
    n = ident.n
    bp, ls = ident.base, ident.ls
    beta_id = bp.of(ident.phi)
    beta_prior = bp.of(ident.phi_prior)
    beta_phys = bp.of(ident.phi_prior_physical if ident.phi_prior_physical is not None
                      else ident.phi_prior)  # fmt: skip
    rel = ls.rel_std
    from aanexo import __version__

    used = ident.samples.use
    fit_err = errors(ident, ident.samples)
    held = ident.held if ident.held is not None else np.zeros(bp.rank, dtype=bool)
    ratio = ident.held_ratio if ident.held_ratio is not None else np.full(bp.rank, np.nan)
    scale = ident.base_scale if ident.base_scale is not None else np.full(bp.rank, np.nan)
    reasons = ident.held_reasons or [None] * bp.rank
    table = {
        "aanexo_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "prior": model_source,
        "files": [r.source for r in ident.recordings],
        "joint_names": list(ident.prior.joint_names),
        "complete_logs": {r.source: r.complete for r in ident.recordings if r.complete is not None},
        "torque": sorted({r.torque for r in ident.recordings}),
        "validate_files": list(validate.files) if validate is not None else [],
        "rate_hz": ident.rate_hz,
        "samples": len(ident.samples),
        "samples_used_per_joint": used.sum(axis=0).tolist(),
        "preprocessing": ident.preprocessing.as_dict(ident.rate_hz),
        "delay_s": ident.delay_s,
        "delays_s": ident.delays,
        "delay_mode": ident.delay_mode,
        "delay_search": [{"delay_s": d, "weighted_residual": r} for d, r in ident.delay_search],
        "regularization": ident.regularization,
        "parameter_names": bp.full_names,
        "pi": ident.phi[: 10 * n].tolist(),
        "joint": ident.phi[10 * n :].tolist(),
        "pi_prior": ident.phi_prior[: 10 * n].tolist(),
        "joint_prior": ident.phi_prior[10 * n :].tolist(),
        "base_parameters": [
            {
                "name": name,
                "wls": float(b),
                "std": _finite(sd),
                "rel_std_percent": None if h else _finite(r),
                "identified": float(bi),
                "prior": float(bpr),
                "prior_physical": float(bph),
                "scale": _finite(sc),
                "std_per_scale": _finite(ra),
                "determined": not bool(h),
                "held_because": why,
            }
            for name, b, sd, r, bi, bpr, bph, sc, ra, h, why in zip(
                bp.names,
                ls.beta,
                ls.std,
                rel,
                beta_id,
                beta_prior,
                beta_phys,
                scale,
                ratio,
                held,
                reasons,
                strict=True,
            )
        ],
        "undetermined": [
            {"name": name, "because": why}
            for name, h, why in zip(bp.names, held, reasons, strict=True)
            if h
        ],
        "rank": {"structural": bp.rank, "data": int((~held).sum())},
        "max_std_per_scale": fitmod.MAX_STD_SCALE,
        "joint_motion": ident.motion.as_dict() if ident.motion is not None else None,
        "refusal": {
            "rule": "refused when the identified model's RMS torque error on its fitting data "
            "exceeds the prior's on any joint by more than the tolerance",
            "tolerance_of_prior_error": idmod.WORSE_TOLERANCE,
            "tolerance_of_torque_limit": idmod.WORSE_TOLERANCE_OF_LIMIT,
        },
        "condition_number": _finite(ls.condition),
        "condition_number_scaled": _finite(ls.condition_scaled),
        # (a joint with no fitted sample has none)
        "residual_std_per_joint": [
            float(v) if k > 0 else None for v, k in zip(ls.sigma, used.sum(axis=0), strict=True)
        ],
        "pseudo_inertia_min_eigenvalue": [
            float(np.linalg.eigvalsh(fitmod.pseudo_inertia(ident.phi[10 * i : 10 * i + 10]))[0])
            for i in range(n)
        ],
        "residual_rms": {"fit": fit_err},
        "notes": ident.notes,
    }
    if validate is not None:
        table["residual_rms"]["validate"] = errors(ident, validate)
        if len(validate.files) > 1:
            table["residual_rms"]["validate_per_file"] = {
                f: errors(ident, validate.of_file(k)) for k, f in enumerate(validate.files)
            }
    return table


def _label(ident: Identification, j: int) -> str:
    return f"joint {j + 1} ({ident.prior.joint_names[j]})"


def _torque_figure(ident: Identification, samples: Samples, title: str, path: Path) -> Path:
    """Per joint: the measured torque with the prior's and the identified model's predictions
    (left), and the residuals, measured − predicted (right); each panel names the joint and its
    RMS values."""
    from aanexo.plots import plt, save_figure

    n = samples.n
    t = samples.t
    fig, axes = plt.subplots(
        n, 2, figsize=(13, 2.0 * n + 1.2), sharex=True, squeeze=False,
        gridspec_kw={"width_ratios": [3, 2]},
    )  # fmt: skip
    pred = {w: ident.predict(w, samples) for w in MODELS}
    err = errors(ident, samples)
    for j in range(n):
        ax, rx = axes[j]
        ax.plot(t, samples.tau[:, j], color="0.55", lw=2.4, label="measured")
        ax.plot(t, pred["prior"][:, j], color="tab:red", lw=0.9, ls="--", label="prior")
        ax.plot(t, pred["identified"][:, j], color="tab:blue", lw=0.9, label="identified")
        ax.set_ylabel(f"τ{j + 1} (N·m)")
        ax.set_title(
            f"{_label(ident, j)}: torque RMS {err['torque_rms'][j]:.3g} N·m",
            fontsize=9, loc="left",
        )  # fmt: skip
        ax.grid(alpha=0.3)
        rx.axhline(0.0, color="0.3", lw=0.6)
        rx.plot(t, samples.tau[:, j] - pred["prior"][:, j], color="tab:red", lw=0.7,
                alpha=0.8, label=f"prior: RMS {err['prior'][j]:.3g}")  # fmt: skip
        rx.plot(t, samples.tau[:, j] - pred["identified"][:, j], color="tab:blue", lw=0.7,
                label=f"identified: RMS {err['identified'][j]:.3g}")  # fmt: skip
        rx.set_title("residual, measured − predicted (N·m)", fontsize=9, loc="left")
        rx.legend(loc="upper right", fontsize=7, ncol=2)
        rx.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def _friction_figure(ident: Identification, samples: Samples, path: Path) -> Path:
    """Per joint: the torque less the identified model's rigid-body and armature torque (what is
    left is friction and the residual) against the joint's speed, with the identified and the
    prior's friction curves ``fv·q̇ + fc·tanh(q̇/ε)``."""
    from aanexo.identify import base as basemod
    from aanexo.plots import plt, save_figure

    n = samples.n
    cols = min(n, 2)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 3.4 * rows + 0.6), squeeze=False)
    w = basemod.regressor(ident.prior, samples.q, samples.qd, samples.qdd)
    no_friction = ident.phi.copy()
    for j in range(n):
        no_friction[10 * n + 3 * j : 10 * n + 3 * j + 2] = 0.0  # keep the armature
    rest = (w @ no_friction).reshape(len(samples), n)
    for j, ax in enumerate(axes.ravel()):
        if j >= n:
            ax.set_visible(False)
            continue
        v = samples.qd[:, j]
        f = samples.tau[:, j] - rest[:, j]
        use = samples.use[:, j]
        ax.scatter(v[~use], f[~use], s=3, color="0.8", label="not fitted (slow)")
        ax.scatter(v[use], f[use], s=3, color="0.3", alpha=0.5, label="fitted samples")
        top = max(float(np.abs(v).max()) if len(v) else 0.0, 0.1)
        grid = np.linspace(-top, top, 401)
        for phi, style, name in ((ident.phi, "-", "identified"),
                                 (ident.phi_prior, "--", "prior")):  # fmt: skip
            qd = np.zeros((len(grid), n))
            qd[:, j] = grid
            jr = ident.prior.joint_regressor(qd, np.zeros_like(qd)).reshape(len(grid), n, -1)
            p = phi[10 * n :].copy()
            p[2::3] = 0.0  # the armature does not act at q̈ = 0 anyway
            fv, fc = phi[10 * n + 3 * j], phi[10 * n + 3 * j + 1]
            ax.plot(grid, jr[:, j] @ p,
                    color="tab:blue" if name == "identified" else "tab:red", ls=style,
                    label=f"{name}: fv {fv:.3g}, fc {fc:.3g}")  # fmt: skip
        ax.axhline(0.0, color="0.3", lw=0.5)
        ax.axvline(0.0, color="0.3", lw=0.5)
        ax.set_title(_label(ident, j), fontsize=9, loc="left")
        ax.set_xlabel(f"q̇{j + 1} (rad/s)")
        ax.set_ylabel("τ − rigid body (N·m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Friction: the torque the rigid bodies and the armature do not explain, "
                 "against speed")  # fmt: skip
    fig.tight_layout()
    return save_figure(fig, path)


def _parameter_figure(ident: Identification, table: dict, path: Path) -> Path:
    """Every base parameter's least-squares estimate with ±2σ error bars and the physically
    consistent fit's value, as a difference from the prior in units of the parameter's scale;
    the held ones (the data do not determine them) at the prior."""
    from aanexo.plots import plt, save_figure

    rows = table["base_parameters"]
    k = len(rows)
    fig, ax = plt.subplots(figsize=(9, 0.24 * k + 1.6))
    y = np.arange(k)[::-1]
    for yi, b in zip(y, rows, strict=True):
        sc = b["scale"] or 1.0
        if not b["determined"]:
            ax.plot(0.0, yi, "x", color="0.5", ms=6)
            continue
        x = (b["wls"] - b["prior"]) / sc
        err = 2 * b["std"] / sc if b["std"] is not None else np.nan
        ax.errorbar(x, yi, xerr=err if np.isfinite(err) else None, fmt="o", color="tab:gray",
                    ms=3, capsize=2, lw=1)  # fmt: skip
        ax.plot((b["identified"] - b["prior"]) / sc, yi, "D", color="tab:blue", ms=3.5)
    ax.plot([], [], "o", color="tab:gray", ms=3, label="least squares ± 2σ")
    ax.plot([], [], "D", color="tab:blue", ms=3.5, label="identified (physical)")
    ax.plot([], [], "x", color="0.5", label="held at the prior: not determined")
    ax.axvline(0.0, color="tab:red", lw=0.8, ls="--", label="prior")
    ax.set_yticks(y)
    ax.set_yticklabels([b["name"] for b in rows], fontsize=7)
    ax.set_xscale("symlog", linthresh=0.1)
    xs = [0.0] + [
        (b[key] - b["prior"] + sign * 2 * (b["std"] or 0.0)) / (b["scale"] or 1.0)
        for b in rows if b["determined"] for key in ("wls", "identified") for sign in (-1, 1)
    ]  # fmt: skip
    xs = [x for x in xs if math.isfinite(x)]
    lo, hi = min(xs), max(xs)
    pad = lambda x: 1.3 * x if abs(x) > 0.1 else x + math.copysign(0.05, x)  # noqa: E731
    ax.set_xlim(pad(lo) if lo < 0 else -0.1, pad(hi) if hi > 0 else 0.1)
    ax.set_xlabel("(β − β_prior) / scale (the parameter's size from the prior; symmetric log)")
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("Base parameters: estimate and uncertainty", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _rms_rows(err: dict, names: list[str]) -> list[list[str]]:
    rows = []
    for j, name in enumerate(names):
        tr = err["torque_rms"][j]
        cells = [f"{j + 1} {name}", f"{tr:.4g}"]
        for which in ("prior", "identified"):
            e = err[which][j]
            pct = f" ({100 * e / tr:.1f} %)" if err["relative"][j] and tr > 0 else ""
            cells.append(f"{e:.4g}{pct}")
        cells.append("yes" if err["moving"][j] else "no")
        rows.append(cells)
    return rows


def _fmt(x) -> str:
    if x is not None and math.isinf(x):
        return "∞"
    return "—" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _pm(b: dict) -> str:
    if not b["determined"]:
        return "held"
    return "—" if b["std"] is None else f"± {b['std']:.2g}"


def _still_note(err: dict, name: str, min_speed: float) -> str | None:
    if any(err["moving"]):
        return None
    return (
        f"{name}: no joint moves in it (fewer than {idmod.MIN_JOINT_SAMPLES} samples faster "
        f"than {min_speed:g} rad/s on every joint): its errors are those of a still pose, "
        "in N·m where a joint carries almost no torque"
    )


def report(
    ident: Identification,
    table: dict,
    validate: Samples | None,
    out: Path,
    figures: bool = True,
    validate_notes: list[str] | None = None,
) -> Path:
    """``out/report.md`` and its figures (``out/figures/``)."""
    n = ident.n
    names = table["joint_names"]
    lines = [
        "# Identification",
        "",
        f"Prior model: `{table['prior']}`. Fitted on {len(table['files'])} recording(s) "
        f"({', '.join(f'`{f}`' for f in table['files'])}); torque from "
        f"{'; '.join(table['torque'])}.",
        "",
        f"- {table['samples']} samples at {ident.rate_hz / table['preprocessing']['decimate']:g} Hz"
        f" after a zero-phase low-pass at {ident.preprocessing.cutoff_hz:g} Hz (order "
        f"{ident.preprocessing.order}); samples used per joint (faster than "
        f"{ident.preprocessing.min_speed:g} rad/s): {table['samples_used_per_joint']}",
        f"- torque delay {', '.join(f'{1e3 * d:.3g}' for d in sorted(set(ident.delays)))} ms "
        f"({DELAY_MODES[ident.delay_mode]})",
        f"- base parameters: {table['rank']['structural']}, of which the data determine "
        f"{table['rank']['data']}"
        + (" (the others keep the prior's values, below)" if table["undetermined"] else "")
        + "; condition number "
        f"of the weighted base regressor {_fmt(table['condition_number'])} "
        f"({_fmt(table['condition_number_scaled'])} with unit columns)",
        f"- residual standard deviation per joint (weighted least squares): "
        f"{', '.join('—' if s is None else f'{s:.3g}' for s in table['residual_std_per_joint'])}"
        " N·m" + (" (—: a joint not fitted)" if None in table["residual_std_per_joint"] else ""),
        "",
    ]
    notes = list(table["notes"]) + list(validate_notes or [])
    lines += [f"> note: {x}" for x in notes]
    if notes:
        lines.append("")
    motion = table.get("joint_motion")
    if motion:
        lines += ["## How each joint moved (fitting data)", ""]
        lines += _table(
            [
                [
                    f"{j + 1} {names[j]}",
                    f"{motion['range_deg'][j]:.3g}",
                    f"{motion['max_speed_rad_s'][j]:.3g}",
                    f"{100 * motion['moving_fraction'][j]:.0f} %",
                    "yes" if motion["moved_enough"][j] else "**no**",
                ]
                for j in range(n)
            ],
            ["joint", "range °", "max speed rad/s", "samples fitted", "moved enough"],
        )
        lines += [
            "",
            f"(“moved enough”: through {idmod.MIN_RANGE_DEG:g}° or more, with "
            f"{100 * idmod.MIN_MOVING_FRACTION:g} % of its samples or more faster than the "
            "minimum speed: the advice the messages give)",
            "",
        ]
    lines += ["## Torque prediction (RMS per joint, N·m)", "", "On the fitting data:", ""]
    header = ["joint", "torque RMS", "prior error", "identified error", "moves"]
    lines += _table(_rms_rows(table["residual_rms"]["fit"], names), header)
    lines += [
        "",
        "(a percentage only where the torque's RMS is at least "
        f"{100 * RELATIVE_FLOOR_OF_LIMIT:g} % of the joint's torque limit)",
    ]
    if "validate" in table["residual_rms"]:
        lines += ["", "On the validation data (not fitted):", ""]
        lines += _table(_rms_rows(table["residual_rms"]["validate"], names), header)
        for f, err in table["residual_rms"].get("validate_per_file", {}).items():
            lines += ["", f"On `{f}` alone:", ""]
            lines += _table(_rms_rows(err, names), header)
    lines.append("")
    fig_dir = out / "figures"
    if figures:
        fig_dir.mkdir(parents=True, exist_ok=True)
        sets = [("fit", ident.samples)] + ([("validate", validate)] if validate else [])
        for kind, samples in sets:
            for k, name in enumerate(samples.files[:MAX_FIGURES]):
                part = samples.of_file(k)
                if not len(part):
                    continue
                stem = Path(name).stem
                path = fig_dir / f"{kind}-{k + 1}-{stem}.png"
                what = "fitting data" if kind == "fit" else "validation data"
                _torque_figure(ident, part, f"{stem} ({what}): measured and predicted torque", path)
                lines += [f"![{kind} {stem}](figures/{path.name})", ""]
    held = table["undetermined"]
    lines += ["## Base parameters the data do not determine", ""]
    if held:
        lines += [
            f"These {len(held)} keep the prior's values (the prior made physical), in the least "
            "squares and in the physical fit: a base parameter is determined when its standard "
            f"deviation is at most {table['max_std_per_scale']:g} times its scale (the size the "
            "prior gives it).",
            "",
        ]
        lines += _table([[f"`{h['name']}`", h["because"]] for h in held], ["base parameter", "why"])
    else:
        lines += ["None: the data determine every base parameter."]
    lines += ["", "## Base parameters", ""]
    lines += _table(
        [
            [
                f"`{b['name']}`",
                _fmt(b["prior"]),
                _fmt(b["wls"]) if b["determined"] else "(held)",
                _pm(b),
                "held" if not b["determined"] else
                ("—" if b["rel_std_percent"] is None else f"{b['rel_std_percent']:.3g}"),
                _fmt(b["identified"]),
            ]
            for b in table["base_parameters"]
        ],
        ["base parameter", "prior", "least squares", "std", "rel. std %",
         "identified (physical)"],
    )  # fmt: skip
    if figures:
        path = _parameter_figure(ident, table, fig_dir / "parameters.png")
        lines += ["", f"![base parameters](figures/{path.name})"]
    lines += ["", "## The identified bodies (link frames of the model file)", ""]
    lines += [
        "Only the base parameters move the torque: a body's own mass or inertia inside a held "
        "combination can differ from the prior's (the physical fit keeps the bodies real), with "
        "the same torques at every state.",
        "",
    ]
    lines += _bodies(ident)
    lines += ["", "## Friction and armature", ""]
    std = {b["name"]: b for b in table["base_parameters"]}
    rows = []
    for j in range(n):
        p = ident.phi[10 * n + 3 * j : 10 * n + 3 * j + 3]
        q = ident.phi_prior[10 * n + 3 * j : 10 * n + 3 * j + 3]
        cells = [f"{j + 1} {names[j]}"]
        for key, a, b in zip(("fv", "fc", "Ia"), p, q, strict=True):
            bp = std.get(f"{key}{j + 1}")
            pm = f" {_pm(bp)}" if bp is not None else ""
            cells.append(f"{a:.4g}{pm} ({b:.4g})")
        rows.append(cells)
    lines += _table(rows, ["joint", "viscous N·m·s/rad", "Coulomb N·m", "armature kg·m²"])
    lines += [
        "",
        "(prior in brackets; ± the least squares' standard deviation where the parameter is a "
        "base parameter of its own, “held” where the data do not determine it)",
        "",
    ]
    if figures:
        path = _friction_figure(ident, ident.samples, fig_dir / "friction.png")
        lines += [f"![friction](figures/{path.name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _bodies(ident: Identification) -> list[str]:
    import tomllib

    rows = []
    new = tomllib.loads(ident.model.to_toml_string())["links"]
    old = tomllib.loads(ident.prior.to_toml_string())["links"]
    for a, b in zip(old, new, strict=True):
        ia, ib = a["inertia"], b["inertia"]
        rows.append(
            [
                a["name"],
                f"{a['mass']:.4g} → {b['mass']:.4g}",
                f"[{', '.join(f'{c:.3g}' for c in a['com'])}] → "
                f"[{', '.join(f'{c:.3g}' for c in b['com'])}]",
                " ".join(f"{ia[k]:.3g}" for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
                + " → "
                + " ".join(f"{ib[k]:.3g}" for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")),
            ]
        )
    return _table(
        rows, ["link", "mass kg", "com m", "inertia about the com (xx yy zz xy xz yz) kg·m²"]
    )


def validation_notes(ident: Identification, validate: Samples | None, recordings=()) -> list[str]:
    """What to say about the validation data: each recording's own notes (a log cut short), and
    each file in which no joint moves."""
    notes = [f"{r.source}: {x}" for r in recordings for x in r.notes]
    if validate is not None:
        for k, f in enumerate(validate.files):
            note = _still_note(errors(ident, validate.of_file(k)), f, ident.preprocessing.min_speed)
            if note:
                notes.append(note)
    return notes


def write(
    ident: Identification,
    out: str | Path,
    *,
    validate: Samples | None = None,
    model_source: str = "",
    figures: bool = True,
    validate_recordings=(),
) -> dict:
    """Write ``out/model.toml``, ``out/identification.json`` and ``out/report.md`` (figures in
    ``out/figures/``); returns the summary table (what the JSON holds). ``validate_recordings``
    (the recordings ``validate`` was prepared from) give their notes to the report."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    files = ", ".join(r.source for r in ident.recordings)
    header = (
        f"# Identified by aanexo identify from {files}\n"
        f"# (prior model: {model_source}); see identification.json and report.md beside it.\n"
    )
    table = summary(ident, validate, model_source)
    vnotes = validation_notes(ident, validate, validate_recordings)
    table["validate_notes"] = vnotes
    (d / "model.toml").write_text(header + ident.model.to_toml_string(), encoding="utf-8")
    (d / "identification.json").write_text(json.dumps(table, indent=2), encoding="utf-8")
    report(ident, table, validate, d, figures, vnotes)
    return table
