"""What ``aanexo identify`` writes: ``model.toml``, ``identification.json`` and ``report.md``
with its figures."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from aanexo.identify import fit as fitmod
from aanexo.identify.data import Samples
from aanexo.identify.identification import Identification

MODELS = ("prior", "identified")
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
    """Per joint, on every sample of ``samples``: the torque's RMS and each model's RMS error."""
    out = {"torque_rms": rms(samples.tau).tolist()}
    for which in (*MODELS, "wls"):
        out[which] = rms(ident.predict(which, samples) - samples.tau).tolist()
    return out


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
    rel = ls.rel_std
    from aanexo import __version__

    used = ident.samples.use
    fit_err = errors(ident, ident.samples)
    table = {
        "aanexo_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "prior": model_source,
        "files": [r.source for r in ident.recordings],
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
                "rel_std_percent": _finite(r),
                "identified": float(bi),
                "prior": float(bpr),
            }
            for name, b, sd, r, bi, bpr in zip(
                bp.names, ls.beta, ls.std, rel, beta_id, beta_prior, strict=True
            )
        ],
        "rank": {"structural": bp.rank, "data": ls.rank},
        "condition_number": _finite(ls.condition),
        "condition_number_scaled": _finite(ls.condition_scaled),
        "residual_std_per_joint": ls.sigma.tolist(),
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


def _torque_figure(ident: Identification, samples: Samples, title: str, path: Path) -> Path:
    from aanexo.plots import plt, save_figure

    n = samples.n
    t = samples.t
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.9 * n + 1.2), sharex=True, squeeze=False)
    pred = {w: ident.predict(w, samples) for w in MODELS}
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(t, samples.tau[:, j], color="0.55", lw=2.4, label="measured")
        ax.plot(t, pred["prior"][:, j], color="tab:red", lw=0.9, ls="--", label="prior")
        ax.plot(t, pred["identified"][:, j], color="tab:blue", lw=0.9, label="identified")
        ax.set_ylabel(f"τ{j + 1} (N·m)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _rms_rows(err: dict, n: int) -> list[list[str]]:
    rows = []
    for j in range(n):
        tr = err["torque_rms"][j]
        cells = [str(j + 1), f"{tr:.4g}"]
        for which in ("prior", "identified"):
            e = err[which][j]
            pct = f" ({100 * e / tr:.1f} %)" if tr > 0 else ""
            cells.append(f"{e:.4g}{pct}")
        rows.append(cells)
    return rows


def _fmt(x) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.4g}"


def report(
    ident: Identification,
    table: dict,
    validate: Samples | None,
    out: Path,
    figures: bool = True,
) -> Path:
    """``out/report.md`` and its figures (``out/figures/``)."""
    n = ident.n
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
        f"- base parameters: {table['rank']['structural']} (the data determine "
        f"{table['rank']['data']}); condition number of the weighted base regressor "
        f"{_fmt(table['condition_number'])} ({_fmt(table['condition_number_scaled'])} with "
        "unit columns)",
        f"- residual standard deviation per joint (weighted least squares): "
        f"{', '.join(f'{s:.3g}' for s in table['residual_std_per_joint'])} N·m",
        "",
    ]
    lines += [f"> note: {x}" for x in table["notes"]]
    if table["notes"]:
        lines.append("")
    lines += ["## Torque prediction (RMS per joint, N·m)", "", "On the fitting data:", ""]
    header = ["joint", "torque RMS", "prior error", "identified error"]
    lines += _table(_rms_rows(table["residual_rms"]["fit"], n), header)
    if "validate" in table["residual_rms"]:
        lines += ["", "On the validation data (not fitted):", ""]
        lines += _table(_rms_rows(table["residual_rms"]["validate"], n), header)
        for f, err in table["residual_rms"].get("validate_per_file", {}).items():
            lines += ["", f"On `{f}` alone:", ""]
            lines += _table(_rms_rows(err, n), header)
    lines.append("")
    if figures:
        fig_dir = out / "figures"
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
    lines += ["## Base parameters", ""]
    lines += _table(
        [
            [
                f"`{b['name']}`",
                _fmt(b["prior"]),
                _fmt(b["wls"]),
                "—" if b["rel_std_percent"] is None else f"{b['rel_std_percent']:.3g}",
                _fmt(b["identified"]),
            ]
            for b in table["base_parameters"]
        ],
        ["base parameter", "prior", "least squares", "rel. std %", "identified (physical)"],
    )
    lines += ["", "## The identified bodies (link frames of the model file)", ""]
    lines += _bodies(ident)
    lines += ["", "## Friction and armature", ""]
    rows = []
    for j in range(n):
        p = ident.phi[10 * n + 3 * j : 10 * n + 3 * j + 3]
        q = ident.phi_prior[10 * n + 3 * j : 10 * n + 3 * j + 3]
        rows.append([str(j + 1)] + [f"{a:.4g} ({b:.4g})" for a, b in zip(p, q, strict=True)])
    lines += _table(rows, ["joint", "viscous N·m·s/rad", "Coulomb N·m", "armature kg·m²"])
    lines += ["", "(prior in brackets)", ""]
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


def write(
    ident: Identification,
    out: str | Path,
    *,
    validate: Samples | None = None,
    model_source: str = "",
    figures: bool = True,
) -> dict:
    """Write ``out/model.toml``, ``out/identification.json`` and ``out/report.md`` (figures in
    ``out/figures/``); returns the summary table (what the JSON holds)."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    files = ", ".join(r.source for r in ident.recordings)
    header = (
        f"# Identified by aanexo identify from {files}\n"
        f"# (prior model: {model_source}); see identification.json and report.md beside it.\n"
    )
    (d / "model.toml").write_text(header + ident.model.to_toml_string(), encoding="utf-8")
    table = summary(ident, validate, model_source)
    (d / "identification.json").write_text(json.dumps(table, indent=2), encoding="utf-8")
    report(ident, table, validate, d, figures)
    return table
