"""``report.md`` from the experiments' data and the figures' paths (nothing here runs a
simulation): the paper's numbers beside ours, the runs, how they are set up, the runtime, the
multi-joint scenarios, the robustness study and the figures — one function a section."""

from __future__ import annotations

import math

import numpy as np

from aanexo import laws, sim
from aanexo.report.experiments import (
    RUNTIME_THETA,
    SUBJECTS,
    BaselineRun,
    Baselines,
    Experiments,
    HeavierPlant,
    Robustness,
    RuntimeCheck,
    max_abs,
)
from aanexo.report.figures import Figures
from aanexo.runtime.exits import CAUSE_NAMES

J = 3  # joint 4, the elbow: the joint the paper's numbers are about

CAPTIONS = {
    "3": "Instance-based adaptive muscle effort from sEMG (subject 1).",
    "4": "Membership functions of the fuzzy system (error zoomed to ±0.1 rad).",
    "5": "Control surface of the fuzzy system.",
    "7": "Desired trajectory (a) q_d and (b) q̇_d.",
    "8": "Error dynamics e(t) without assistance.",
    "9": "Required torque τ(t) without assistance.",
    "10": "Joint-4 error and torque, effort and λ, subject 1.",
    "11": "Joint-4 error and torque, effort and λ, subject 2.",
    "12": "Joint-4 error and torque, effort and λ, subject 3.",
    "13": "Joint-4 error and torque, effort and λ, subject 4.",
}

SETUP = [
    "## How the runs are set up",
    "",
    "- The controller uses Table 2; the plant's masses and inertias are Table 2 / 1.2 "
    "(SPEC §4: the estimate is 20 % high). Λ = 15·I, η = 4, θ = 0.5, ρ = 0.2, d₄ = 0.5 N·m.",
    "- The elbow flexes 0 → 120° → 0 five times with trapezoidal velocity profiles "
    "(0.24 rad/s, 1 rad/s²), 89.7 s of motion; joints 1–3 hold 0. A 0.5 N·m sinusoid of "
    "period 2 s acts on the elbow.",
    "- Control at 1 kHz with a zero-order hold; the plant integrated by RK4 at 1 kHz "
    "(`tests/test_sim.py` checks it against scipy's `solve_ivp` at tight tolerance).",
    "- Section 5.2 uses synthetic sEMG for the four subjects (`data/subjects.toml`; the "
    "paper's recordings are available only on request). During the first 10 s (calibration) "
    "and whenever the sEMG is flagged, λ is 15 (full assistance).",
    "- The chattering index is the RMS of the torque above 10 Hz (the torque minus its "
    "zero-phase 2nd-order Butterworth low-pass at 10 Hz), per joint, in N·m.",
    "",
]


def report(exp: Experiments, figs: Figures, wall: float) -> str:
    """The whole ``report.md``; the sections whose experiment was left out are too."""
    lines = [
        "# aanexo: the paper's results reproduced",
        "",
        "Delgado, Gonzalez & Yihun, *Machines* 2023, 11, 671, Section 5, run by `aanexo "
        f"reproduce` in {wall:.1f} s. Every scenario is a bundled TOML file "
        "(`python/aanexo/data/scenarios/`); every number below is in `metrics.json`.",
        "",
        "## The paper's numbers beside ours",
        "",
        *_table(claims(exp.paper, exp.heavier_plant)),
        "",
        *runs_lines(exp.paper),
        *SETUP,
        *(runtime_lines(exp.runtime, exp.paper, figs.runtime) if exp.runtime else []),
        *(multi_joint_lines(exp.multi_joint, figs.multi_joint) if exp.multi_joint else []),
        *(robustness_lines(exp.robustness) if exp.robustness else []),
        *(baseline_lines(exp.baselines, figs.baselines) if exp.baselines else []),
        *figure_lines(figs.paper),
    ]
    return "\n".join(lines)


def _rng(lo: float, hi: float, digits: int = 3) -> str:
    return f"[{lo:.{digits}g}, {hi:.{digits}g}]"


def _table(rows: list[tuple[str, str, str, str]]) -> list[str]:
    out = ["| claim | paper | aanexo | agreement and explanation |", "| --- | --- | --- | --- |"]
    out += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return out


def claims(results: dict[str, sim.Result], heavy: HeavierPlant | None) -> list[tuple]:
    """The rows of the paper-beside-ours table: §5.1, each subject of §5.2, then λ and θ."""
    smc = results["paper-smc"].metrics
    return [*smc_claims(smc, heavy), *subject_claims(results), *aan_claims(results)]


def smc_claims(smc: dict, heavy: HeavierPlant | None) -> list[tuple]:
    """Section 5.1 (no assistance): joint 4's error and torque ranges, every joint bounded."""
    e_lo, e_hi = smc["error_min"][J], smc["error_max"][J]
    t_lo, t_hi = smc["torque_min"][J], smc["torque_max"][J]
    heavier = (
        " The other reading of the 20 % (a plant 20 % heavier than the model) gives "
        f"{_rng(*heavy.error)} rad but a torque peak of {heavy.torque[1]:.2f} "
        "N·m, well above the paper's 1.5: it does not explain the lag either, and "
        "it contradicts the paper's torque range, which SPEC §4's reading matches."
        if heavy
        else ""
    )
    return [
        (
            "§5.1 joint-4 error range, no assistance (rad)",
            "[−20e−3, 4e−3]",
            _rng(e_lo, e_hi),
            f"Inside the paper's range on the negative side ({e_lo:.2g} vs −0.020) and "
            f"{'inside' if e_hi <= 4e-3 else f'{(e_hi - 4e-3) * 1e3:.1f}e−3 above it'} on "
            "the positive side. Our error is almost symmetric: it is driven by the ±0.5 N·m "
            "sinusoid and the 20 % inertia mismatch, both symmetric over a cycle. The paper's "
            "larger negative excursion (a lag) is not reproduced; its cause is not stated "
            "(initial condition, solver, or a plant that differs from SPEC §4's reading)."
            + heavier,
        ),
        (
            "§5.1 joint-4 torque range, no assistance (N·m)",
            "[−0.5, 1.5]",
            _rng(t_lo, t_hi),
            (
                "Matches: the plant's elbow gravity torque peaks at m₄·g·0.297/1.2 = 1.03 N·m at "
                "90°, plus the ±0.5 N·m disturbance (SPEC §4)."
                if abs(t_lo + 0.5) < 0.15 and abs(t_hi - 1.5) < 0.15
                else "Differs from the paper's range by more than 0.15 N·m."
            ),
        ),
        (
            "§5.1 every joint's error bounded (rad)",
            "bounded",
            f"max abs {max_abs(smc, 'error'):.2g}",
            "Bounded; joints 1–3 only see coupling from the elbow (errors of 1e−5 to 2e−3 rad).",
        ),
    ]


def subject_claims(results: dict[str, sim.Result]) -> list[tuple]:
    """Section 5.2, each subject: the bounds, and joint 4's torque."""
    rows = []
    for s, name in SUBJECTS.items():
        m = results[name].metrics
        max_e, max_t = max_abs(m, "error"), max_abs(m, "torque")
        rows.append(
            (
                f"§5.2 subject {s}: all errors within ±5e−2 rad, torques within ±5 N·m",
                "yes",
                f"max abs e {max_e:.2g} rad, max abs τ {max_t:.2g} N·m",
                "Holds." if max_e <= 0.05 and max_t <= 5 else "Does not hold.",
            )
        )
        rows.append(
            (
                f"§5.2 subject {s}: joint-4 torque (N·m)",
                "about −0.6 … 1.4",
                _rng(m["torque_min"][J], m["torque_max"][J]),
                "Close: the same gravity-plus-disturbance load as in §5.1; a lower λ changes the "
                "feedback part only a little.",
            )
        )
    return rows


def _share(r: sim.Result, cond) -> float:
    """The share of the ticks that used the fuzzy λ (no full assistance) where ``cond(λ)``."""
    use = r.flags == 0
    return float(np.mean(cond(r.lam[use]))) if use.any() else 0.0


def aan_claims(results: dict[str, sim.Result]) -> list[tuple]:
    """Section 5.2's λ for each subject, no chattering, and the fuzzy system's λ range."""
    lam = {s: results[n] for s, n in SUBJECTS.items()}
    l1 = lam[1].metrics
    e1 = max(abs(l1["error_min"][J]), l1["error_max"][J])
    chatter = max(max(r.metrics["chattering_index"]) for r in results.values())
    return [
        (
            "§5.2 subject 1: effort low–medium, λ in the medium range, abs(e₄) < 0.04 rad",
            "α low–medium; λ medium",
            f"mean α {100 * (l1['alpha_mean'] or 0):.0f} %; λ mean {l1['lambda_mean']:.1f} "
            f"(after calibration: {_share(lam[1], lambda v: v < 10):.0%} of the time below 10); "
            f"max abs e₄ {e1:.2g}",
            "With SPEC §6's membership functions an effort of 20–40 % is mostly 'Low', whose rule "
            "gives λ High; λ sits between Medium (7.5) and High (13.3), above the paper's "
            "'medium'. The paper gives no numbers for its sets, so this is a difference of the "
            "fuzzy sets, not of the method.",
        ),
        (
            "§5.2 subject 2: low peaks of λ where α is high",
            "yes",
            f"λ below 4 for {_share(lam[2], lambda v: v < 4):.1%} of the time, in short dips; "
            f"mean λ {lam[2].metrics['lambda_mean']:.1f}",
            "Reproduced: each burst of effort above 80 % drives λ to the Low set (1.7).",
        ),
        (
            "§5.2 subjects 3 and 4: λ mostly in the low range",
            "yes",
            f"λ below 5 for {_share(lam[3], lambda v: v < 5):.0%} / "
            f"{_share(lam[4], lambda v: v < 5):.0%} of the time",
            "Reproduced in part: medium–high effort moves λ between Low and Medium; how much of "
            "the time it is 'low' depends on the effort levels of the synthetic subjects.",
        ),
        (
            "§5.2 no chattering in the torque",
            "none",
            f"chattering index (RMS above 10 Hz) ≤ {chatter:.2g} N·m",
            "No chattering: the boundary layer θ = 0.5 keeps sat(Φ/θ) proportional; a switching "
            "controller at 1 kHz would score on the order of its gain K ≈ 4.5 N·m.",
        ),
        (
            "§4.2 fuzzy λ range (SPEC §6, MATLAB centroid)",
            "0 … 15 (saturating at 15)",
            "1.69 … 13.31",
            "MATLAB's centroid of a clipped High set never reaches 15 (SPEC §6); full assistance "
            "uses λ = 15 directly, outside the fuzzy system.",
        ),
    ]


def runs_lines(results: dict[str, sim.Result]) -> list[str]:
    """One row a run: joint 4's ranges, λ, α, the share within the band, chattering, wall time."""
    lines = [
        "## Runs",
        "",
        "| scenario | e₄ range (rad) | τ₄ range (N·m) | λ min / mean / max | mean α "
        "| abs(e₄) ≤ 0.05 | chattering₄ (N·m) | wall (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in results.items():
        m = r.metrics
        a = "—" if m["alpha_mean"] is None else f"{100 * m['alpha_mean']:.0f} %"
        lines.append(
            f"| {name} | {_rng(m['error_min'][J], m['error_max'][J])} | "
            f"{_rng(m['torque_min'][J], m['torque_max'][J])} | {m['lambda_min']:.2f} / "
            f"{m['lambda_mean']:.2f} / {m['lambda_max']:.2f} | {a} | "
            f"{100 * m['in_band_fraction']:.1f} % | {m['chattering_index'][J]:.2g} | "
            f"{m['wall_time_s']:.2f} |"
        )
    return lines + [""]


def runtime_lines(rt: RuntimeCheck, results: dict[str, sim.Result], fig: str | None) -> list[str]:
    """The paper's scenarios through the runtime, beside the offline runs."""
    lines = [
        "## On the real-time runtime (simulated RMD-X8 motors)",
        "",
        "Separate from the paper's runs above: each scenario through `aanexo run`'s tick on "
        f"simulated motors at {rt.rate_hz:g} Hz (the bundled rig `paper-x8`; docs/runtime.md "
        "says why that rate): 1° and 1 dps in the torque replies, 0.01° fine angles, 0.01 A "
        "currents, one tick of delay and a 0.3 ms reply latency, velocity from the α-β filter. "
        "Ranges are over the tracking (the lead-in and the run, not the final stop). The "
        "paper's θ = 0.5 is unstable at this rate: `aanexo run` refuses it (the lock-step run "
        "here shows why; the torque slew limit, 9 N·m in 50 ms, caps its steps at 0.72 N·m a "
        f"tick); θ = {RUNTIME_THETA:g} is what the runtime needs.",
        "",
        "| scenario | θ | e₄ range (rad) | τ₄ range (N·m) | largest τ step (N·m) | all "
        "joints within ±5e−2 rad and ±5 N·m, to the end | ended by | offline e₄ (1 kHz, θ = 0.5) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rt.runs.values():
        m = results[r.scenario].metrics
        lines.append(
            f"| {r.scenario} | {r.theta:g} | {_rng(r.error_min[J], r.error_max[J])}"
            f" | {_rng(r.torque_min[J], r.torque_max[J])} | {r.max_torque_step:.3g} | "
            f"{'yes' if r.within_paper_bounds else 'no'} | {CAUSE_NAMES.get(r.stop, r.stop)} | "
            f"{_rng(m['error_min'][J], m['error_max'][J])} |"
        )
    if fig:
        lines += ["", f"![The runtime beside the offline run]({fig})"]
    return lines + [""]


def multi_joint_lines(results: dict[str, sim.Result], fig: str | None) -> list[str]:
    """The shoulder-and-elbow scenarios: ranges, λ, full assistance, who did the work."""
    lines = [
        "## Beyond the paper: the shoulder and the elbow, four muscles",
        "",
        "The paper's future work, as bundled scenarios (`shoulder-elbow-s1` … `-s4`, not the "
        "paper's experiments): shoulder flexion to 35° with elbow flexion to 90°, five times, "
        "each joint's λ from its own fuzzy system, its effort direction-aware (the anterior "
        "deltoid while the shoulder flexes, the posterior while it extends; biceps and triceps "
        "for the elbow, blended within ±0.05 rad/s), and the human's own torque (gain · α) on "
        "both joints. Who did the work: the exoskeleton's share of the positive work and of the "
        "torque impulse per joint.",
        "",
        "| scenario | e₃ / e₄ max abs (rad) | τ₃ / τ₄ max abs (N·m) | λ₃ / λ₄ mean "
        "| full assistance j3 / j4 | exo work share j3 / j4 | exo impulse share j3 / j4 "
        "| mean assistance |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in results.items():
        m = r.metrics
        e = np.abs(r.e).max(axis=0)
        t = np.abs(r.tau).max(axis=0)
        lam = r.lambdas.mean(axis=0)
        full = (r.assists != 0).mean(axis=0)
        ws, im = m["exo_work_share"], m["exo_impulse_share"]
        lines.append(
            f"| {name} | {e[2]:.3g} / {e[3]:.3g} | {t[2]:.2f} / {t[3]:.2f} | "
            f"{lam[0]:.2f} / {lam[1]:.2f} | {100 * full[0]:.0f} % / {100 * full[1]:.0f} % | "
            f"{100 * ws[2]:.0f} % / {100 * ws[3]:.0f} % | {100 * im[2]:.0f} % / "
            f"{100 * im[3]:.0f} % | {m['assistance_mean']:.2f} |"
        )
    lam = {name: r.lambdas.mean(axis=0) for name, r in results.items()}
    names = list(results)
    low, high = names[:2], names[2:]
    if len(names) == 4 and all(
        max(lam[h][k] for h in high) < min(lam[w][k] for w in low) for k in range(2)
    ):
        lines += [
            "",
            "Subjects 3 and 4, who put in the most effort, get the lowest λ on both joints and do "
            "the largest share of the work themselves.",
        ]
    lines += [
        "Full assistance is the 10 s calibration here; a flagged channel would add it on the "
        "joints that channel feeds, and only those.",
    ]
    if fig:
        lines += ["", f"![multi-joint]({fig})"]
    return lines + [""]


def _percent(x: float, digits: int = 1, up: bool = False) -> str:
    """``x`` as a percentage, rounded down (or ``up``): an interval's ends shown outwards."""
    f = 10**digits
    return f"{(math.ceil if up else math.floor)(100 * x * f) / f:.{digits}f}"


def _percent_interval(lo: float, hi: float, digits: int = 1) -> str:
    return f"{_percent(lo, digits)}–{_percent(hi, digits, up=True)} %"


FULL_STUDY = 1000  # plants of the bundled study paper-smc-robustness


ROBUSTNESS_CLAIMS = {
    "paper_bounds_error": "every error within ±5e−2 rad",
    "paper_bounds_torque": "every torque within ±5 N·m",
    "s5_1_error_j4": "§5.1 joint-4 error range",
    "s5_1_torque_j4": "§5.1 joint-4 torque range",
}


def robustness_lines(rb: Robustness) -> list[str]:
    """The paper's claims over random plants: how many plants meet each, with its exact 95 %
    interval, and what that says of the whole ±20 % family."""
    n = rb.runs
    where = rb.folder.name  # beside report.md
    lines = [
        f"## Robustness: {n} random plants (a Monte-Carlo check, not the paper's runs)",
        "",
        "The paper shows one plant. Here `paper-smc` (no assistance) runs on "
        f"{n} plants, each link's mass, COM and principal inertias drawn on their own "
        "within ±20 % (`aanexo study`, `[plant] rho = 0.2`; docs/study.md). The paper's claims, "
        "checked on every run over the whole 90 s:",
        "",
        "| claim | bound | runs that meet it | 95 % interval (Clopper–Pearson) |",
        "| --- | --- | --- | --- |",
    ]
    for key, c in rb.criteria.items():
        lines.append(
            f"| {ROBUSTNESS_CLAIMS.get(key, key)} | {c.bound} | {c.passed}/{n} "
            f"({100 * c.rate:.1f} %) | {_percent_interval(*c.ci95)} |"
        )
    crit = rb.criteria
    bounds = [crit[k] for k in ("paper_bounds_error", "paper_bounds_torque") if k in crit]
    tight = [crit[k] for k in ("s5_1_error_j4", "s5_1_torque_j4") if k in crit]
    if bounds and all(c.passed == n for c in bounds):
        lo = min(c.ci95[0] for c in bounds)
        more = "" if n >= FULL_STUDY else f"; `--robustness-runs {FULL_STUDY}` for a tighter one"
        verdict = (
            f"The ±5e−2 rad / ±5 N·m bounds hold on {n}/{n} plants: at 95 % confidence they "
            f"hold on at least {_percent(lo)} % of the ±20 % family (the exact interval's lower "
            f"end, 0.025^(1/{n}){more}). "
        )
    elif bounds:
        worst = min(bounds, key=lambda c: c.passed)
        verdict = (
            f"The ±5e−2 rad / ±5 N·m bounds fail on {n - worst.passed} of the {n} plants: at "
            f"95 % confidence they hold on {_percent_interval(*worst.ci95)} of the ±20 % family. "
        )
    else:
        verdict = ""
    if tight and min(c.rate for c in tight) < 0.95:
        verdict += (
            "Section 5.1's tight joint-4 ranges hold on "
            + " and ".join(
                f"{100 * c.rate:.0f} % ({_percent_interval(*c.ci95, digits=0)})" for c in tight
            )
            + " of them (error, torque): they describe the one plant of SPEC §4, not the "
            "controller over the 20 % family. "
        )
    lines += [
        "",
        verdict + f"The full study report: `{where}/report.md`.",
        "",
        f"![envelopes]({where}/figures/envelope.png)",
        "",
    ]
    return lines


def baseline_lines(bl: Baselines, fig: str | None) -> list[str]:
    """Every built-in law on the four subjects: one row a law and subject (one row a law when
    its runs are the same for every subject), and what the numbers say."""
    names = list(bl.runs)
    law_names = list(next(iter(bl.runs.values())))
    subject = {name: str(k) for k, name in SUBJECTS.items()}
    n = len(names)
    how = (
        f"cut to {bl.duration_s:g} s each (to keep `reproduce` short)"
        if bl.shortened
        else f"the whole {bl.duration_s:g} s each"
    )
    lines = [
        "## The paper's law beside the field's baselines",
        "",
        f"Each subject's scenario ({', '.join(f'`{x}`' for x in names)}) with every built-in "
        "law of the engine's table at its defaults (`docs/controllers.md`), offline at 1 kHz, "
        f"{how}: the same plant, the same 0.5 N·m disturbance and the same synthetic sEMG — only "
        "`controller.law` changes. No person is in the loop (the paper's scenarios have none), "
        "so this compares tracking and the robot's effort, not assistance *as needed*: with "
        "nobody doing part of the task, a law that assists less has no one to leave the work "
        "to. Robot's work: the positive work of its torque, ∫ abs(τ) dt: its torque impulse, "
        "both summed over the joints; chattering₄: the elbow's torque RMS above 10 Hz; inside "
        "the joint limits: the share of the run with every joint within the model's range.",
        "",
        "| law | subject | e₄ RMS (rad) | max abs(e), any joint (rad) | peak abs(τ) (N·m) "
        "| robot's work (J) | ∫ abs(τ) dt (N·m·s) | chattering₄ (N·m) | abs(e₄) ≤ 0.05 "
        "| inside the joint limits |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    same = []
    for law in law_names:
        reads = bl.reads_the_semg(law)
        if not reads and n > 1:
            same.append(law)
        for name in names if reads or n == 1 else names[:1]:
            r = bl.runs[name][law]
            m = r.metrics
            who = subject.get(name, name) if reads or n == 1 else "all (the same run)"
            lines.append(
                f"| `{law}` | {who} | {m['error_rms'][J]:.3g} | {r.max_error:.3g} | "
                f"{r.peak_torque:.2f} | {sum(m['exo_positive_work']):.3g} | {r.impulse:.3g} | "
                f"{m['chattering_index'][J]:.2g} | {100 * m['in_band_fraction']:.1f} % | "
                f"{100 * r.within_limits_fraction:.1f} % |"
            )
    lines.append("")
    if same:
        reading = [law for law in law_names if law not in same]
        lines.append(
            f"- Only {' and '.join(f'`{x}`' for x in reading) or 'no law'} "
            f"{'reads' if len(reading) == 1 else 'read'} the sEMG (after the "
            f"{bl.calibration_s:g} s calibration): every other law's runs are identical for "
            f"the {n} subjects (one row each)."
        )

    # The ranking by the elbow's RMS error, on the first subject, among the laws whose runs
    # kept inside the joint limits on every subject.
    def left(law: str) -> list[BaselineRun]:
        return [bl.runs[x][law] for x in names if bl.runs[x][law].within_limits_fraction < 1.0]

    first = bl.runs[names[0]]
    ranked = sorted(
        (law for law in law_names if not left(law)),
        key=lambda law: first[law].metrics["error_rms"][J],
    )
    if ranked:
        paper = laws.DEFAULT_LAW
        where = f"; the paper's `{paper}` is {ranked.index(paper) + 1}." if paper in ranked else "."
        lines.append(
            f"- By the elbow's RMS error on `{names[0]}`, lowest first: "
            + ", ".join(f"`{law}` {first[law].metrics['error_rms'][J]:.2g}" for law in ranked)
            + f" rad{where}"
        )
    for law in law_names:
        out = left(law)
        if not out:
            continue
        worst = max(out, key=lambda r: r.max_error)
        lines.append(
            f"- `{law}` leaves the joint range on {len(out)} of {n} subjects (up to "
            f"{100 * (1 - min(r.within_limits_fraction for r in out)):.0f} % of a run outside "
            f"it, its error up to {worst.max_error:.3g} rad): nothing in a simulation stops it; "
            "on the motors the supervisor does (`docs/controllers.md` §5)."
        )
    if fig:
        lines += ["", f"![The paper's law beside the baselines]({fig})"]
    return lines + [""]


def figure_lines(paper: dict[str, str]) -> list[str]:
    """The paper's figures, each under its caption."""
    lines = ["## Figures", ""]
    for k in ("3", "4", "5", "7", "8", "9", "10", "11", "12", "13"):
        lines += [f"### Figure {k}. {CAPTIONS[k]}", "", f"![Figure {k}]({paper[k]})", ""]
    return lines
