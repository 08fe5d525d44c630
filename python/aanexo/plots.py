"""Figures people would rather look at than read: membership functions (the paper's Figure 4)
and the fuzzy control surface (Figure 5). matplotlib, drawn off-screen."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from aanexo.fuzzy import FuzzySystem  # noqa: E402


def _mf_panel(ax, fis: FuzzySystem, k: int, output: bool, xlim=None) -> None:
    var = (fis.outputs if output else fis.inputs)[k]
    lo, hi = xlim or var.range
    x = np.linspace(lo, hi, 1001)
    for m, mf in enumerate(var.mfs):
        if mf.type in ("constant", "linear"):
            continue
        ax.plot(x, fis.membership(k, m, x, output=output), label=mf.name)
    ax.set_xlim(lo, hi)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(f"{'output' if output else 'input'} '{var.name}'")
    ax.set_ylabel("membership")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def plot_membership(fis: FuzzySystem, path: str | os.PathLike | None = None, xlims=None):
    """Every variable's membership functions, one panel each (Figure 4). ``xlims`` maps a
    variable's position (inputs first, then outputs) to a zoomed range."""
    panels = [(k, False) for k in range(fis.n_inputs)]
    if fis.kind == "mamdani":
        panels += [(k, True) for k in range(fis.n_outputs)]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for n, (ax, (k, out)) in enumerate(zip(axes[0], panels, strict=True)):
        _mf_panel(ax, fis, k, out, (xlims or {}).get(n))
    fig.suptitle(f"membership functions of '{fis.name}'")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def plot_surface(
    fis: FuzzySystem,
    path: str | os.PathLike | None = None,
    *,
    i: int = 0,
    j: int = 1,
    output: int = 0,
    n: int = 101,
    xlim=None,
    ylim=None,
    with_membership: bool = True,
):
    """The control surface over inputs ``i``, ``j`` (Figure 5), with the membership functions
    (Figure 4) beneath it unless ``with_membership=False``."""
    X, Y, Z = fis.surface(i, j, n, output=output, xlim=xlim, ylim=ylim)
    ins, out = fis.inputs, fis.outputs[output]
    panels = []
    if with_membership:
        panels = [(i, False, xlim), (j, False, ylim)]
        if fis.kind == "mamdani":
            panels.append((output, True, None))
    fig = plt.figure(figsize=(4.2 * max(len(panels), 2), 9.0 if panels else 5.5))
    grid = fig.add_gridspec(
        2 if panels else 1, max(len(panels), 1), height_ratios=[1.6, 1][: 2 if panels else 1]
    )
    ax = fig.add_subplot(grid[0, :], projection="3d")
    ax.plot_surface(X, Y, Z, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel(ins[i].name)
    ax.set_ylabel(ins[j].name)
    ax.set_zlabel(out.name)
    ax.set_title(f"control surface of '{fis.name}': {out.name}({ins[i].name}, {ins[j].name})")
    ax.view_init(elev=28, azim=-130)
    for c, (k, is_out, lim) in enumerate(panels):
        _mf_panel(fig.add_subplot(grid[1, c]), fis, k, is_out, lim)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def _shade(ax, t, mask, color, label):
    """Shade the stretches where ``mask`` holds."""
    if not mask.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(
            t[a],
            t[min(b, len(t) - 1)],
            color=color,
            alpha=0.15,
            lw=0,
            label=label if k == 0 else None,
        )


def plot_effort(trace, path: str | os.PathLike | None = None, *, title: str = "", unit: str = ""):
    """The paper's Figure 3: raw and filtered sEMG, the RMS with the adaptive threshold β, and
    the effort α; the calibration and any flagged stretches shaded."""
    t = trace.t
    raw, filt, rms, beta, alpha = (
        np.asarray(a) if a.ndim == 1 else a[:, 0]
        for a in (trace.raw, trace.filtered, trace.rms, trace.beta, trace.alpha)
    )
    cal = trace.calibrating if trace.calibrating.ndim == 1 else trace.calibrating[:, 0]
    bad = (trace.quality if trace.quality.ndim == 1 else trace.quality[:, 0]) != 0
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
    u = f" ({unit})" if unit else ""
    axes[0].plot(t, raw, lw=0.4, color="0.35")
    axes[0].set_ylabel(f"raw sEMG{u}")
    axes[1].plot(t, filt, lw=0.4, color="tab:blue")
    axes[1].set_ylabel(f"band-passed{u}")
    axes[2].plot(t, rms, lw=0.9, color="tab:blue", label="RMS γ")
    axes[2].plot(t, beta, lw=1.4, color="tab:red", label="adaptive maximum β")
    axes[2].set_ylabel(f"RMS{u}")
    axes[2].legend(loc="upper right", fontsize=8)
    axes[3].plot(t, 100 * alpha, lw=0.9, color="tab:green")
    axes[3].set_ylabel("effort α (%)")
    axes[3].set_ylim(-2, 102)
    axes[3].set_xlabel("time (s)")
    for ax in axes:
        _shade(ax, t, cal, "tab:orange", "calibration")
        _shade(ax, t, bad & ~cal, "tab:red", "flagged")
        ax.grid(alpha=0.3)
    axes[3].legend(loc="upper right", fontsize=8)
    fig.suptitle(title or "instance-based adaptive muscle effort from sEMG")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def fixed_margins(
    fig, left=0.75, right=0.2, bottom=0.55, top=0.6, wspace=0.35, hspace=0.45
) -> None:
    """Place the axes with margins in inches (``wspace``/``hspace`` as fractions of an axes):
    what ``tight_layout`` finds for plain panels, without its extra drawing pass (half the
    time of a many-panel figure)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(
        left=left / w,
        right=1 - right / w,
        bottom=bottom / h,
        top=1 - top / h,
        wspace=wspace,
        hspace=hspace,
    )


def save_figure(fig, path, dpi: int = 110):
    """Write a figure and close it; returns ``path``."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def mark(fig, marks: dict[str, float]) -> None:
    """A dotted vertical line at each of ``marks`` (times by label: a session's "stop began") on
    every axes of ``fig``, named at the top of the first."""
    for k, ax in enumerate(fig.axes):
        for label, t in marks.items():
            ax.axvline(t, color="k", ls=":", lw=1.0, label=label)
            if k == 0:
                ax.text(
                    t, 1.0, f" {label}", transform=ax.get_xaxis_transform(), fontsize=8, va="bottom"
                )


def _save(fig, path, marks: dict[str, float] | None = None):
    mark(fig, marks or {})
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_trajectory(result, path=None):
    """The desired trajectory: q_d and q̇_d (the paper's Figure 7)."""
    fig, (a, b) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for k in range(result.q_d.shape[1]):
        a.plot(result.t, np.rad2deg(result.q_d[:, k]), label=f"joint {k + 1}")
        b.plot(result.t, result.qd_d[:, k], label=f"joint {k + 1}")
    a.set_ylabel("q_d (deg)")
    b.set_ylabel("q̇_d (rad/s)")
    b.set_xlabel("time (s)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{result.scenario.name}: desired trajectory (a) q_d, (b) q̇_d")
    fig.tight_layout()
    return _save(fig, path, result.marks)


def _per_joint(result, data, ylabel, title, path, band=None):
    n = data.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.9 * n + 1), sharex=True, squeeze=False)
    for k, ax in enumerate(axes[:, 0]):
        ax.plot(result.t, data[:, k], lw=0.8)
        if band is not None:
            for s in (-band, band):
                ax.axhline(s, color="tab:red", lw=0.8, ls="--")
        ax.set_ylabel(f"joint {k + 1}\n{ylabel}")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{result.scenario.name}: {title}")
    fig.tight_layout()
    return _save(fig, path, result.marks)


def plot_errors(result, path=None):
    """Tracking errors e(t) of every joint (Figure 8), with the ±5e-2 rad bound."""
    return _per_joint(result, result.e, "e (rad)", "error dynamics e(t)", path)


def plot_torques(result, path=None):
    """Commanded torques τ(t) of every joint (Figure 9)."""
    return _per_joint(result, result.tau, "τ (N·m)", "required torque τ(t)", path)


def plot_tau_ext(result, path=None, true=None):
    """The person's torque per joint as the momentum observer estimated it (``τ_ext``: all the
    controller's model does not explain), with the simulated person's true torque beside it
    when there is one (``true``, one column a joint; else ``result.tau_human``)."""
    true = result.tau_human if true is None else true
    n = result.tau_ext.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.9 * n + 1), sharex=True, squeeze=False)
    for k, ax in enumerate(axes[:, 0]):
        if true is not None:
            ax.plot(result.t, true[:, k], lw=1.6, color="0.7", label="simulated person (true)")
        ax.plot(result.t, result.tau_ext[:, k], lw=0.8, color="tab:blue", label="τ_ext (observer)")
        ax.set_ylabel(f"joint {k + 1}\nτ_ext (N·m)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{result.scenario.name}: the person's torque, estimated by the observer")
    fig.tight_layout()
    return _save(fig, path, result.marks)


def plot_aan(result, path=None):
    """The assist-as-needed panels of Figures 10–13: joint error and torque, the effort α (left
    out when there was no sEMG: a session without it) and the controller parameter λ,
    full-assistance stretches shaded."""
    j = result.aan_joint
    t = result.t
    effort = bool(np.isfinite(result.alpha).any())
    fig, axes = plt.subplots(3 + effort, 1, figsize=(10, 7 + 2 * effort), sharex=True)
    axes[0].plot(t, result.e[:, j], lw=0.8)
    axes[0].set_ylabel(f"e{j + 1} (rad)")
    axes[1].plot(t, result.tau[:, j], lw=0.8, color="tab:purple")
    axes[1].set_ylabel(f"τ{j + 1} (N·m)")
    if effort:
        axes[2].plot(t, 100 * result.alpha, lw=0.8, color="tab:green")
        axes[2].set_ylabel("effort α (%)")
        axes[2].set_ylim(-2, 102)
    axes[-1].plot(t, result.lam, lw=0.8, color="tab:red")
    axes[-1].set_ylabel("λ")
    axes[-1].set_ylim(0, 15.5)
    axes[-1].set_xlabel("time (s)")
    full = result.flags != 0
    for ax in axes:
        _shade(ax, t, full, "tab:orange", "full assistance (calibration or fault)")
        ax.grid(alpha=0.3)
    axes[-1].legend(loc="lower right", fontsize=8)
    what = "sEMG effort, λ" if effort else "λ (no sEMG)"
    fig.suptitle(f"{result.scenario.name}: joint {j + 1} error and torque, {what}")
    fig.tight_layout()
    return _save(fig, path, result.marks)


def plot_result(result, out_dir) -> list:
    """Every figure of one run into ``out_dir``; returns the paths."""
    from pathlib import Path

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    name = result.scenario.name
    paths = []
    for suffix, fn in (
        ("trajectory", plot_trajectory),
        ("errors", plot_errors),
        ("torques", plot_torques),
    ):
        p = d / f"{name}_{suffix}.png"
        fn(result, p)
        paths.append(p)
    if result.scenario.aan:
        p = d / f"{name}_aan.png"
        plot_aan(result, p)
        paths.append(p)
        trace = result.effort_trace()
        if trace is not None:
            p = d / f"{name}_effort.png"
            fig = plot_effort(trace, title=f"{name}: adaptive sEMG effort", unit="mV")
            _save(fig, p, result.marks)
            paths.append(p)
    return paths
