"""One session's numbers for the subject's progress report, from its log alone.

:func:`measure` reads a :class:`aanexo.runtime.review.Recorded` (``review.load``) and returns a
:class:`Session`: one row of the per-session table (:data:`COLUMNS` says what each column is)
and one row a movement (the spread the trend figures show). The tracking part of the session
(enable and run) is read through :func:`aanexo.runtime.review.tracking_result`, so the tracking
error, λ, the effort and the robot's share of the work are the numbers ``aanexo session report``
gives for the same log. Columns are read by name, never by position.

A *movement* is one stroke of a joint's reference: a stretch of the run where the reference
velocity keeps one sign and the reference moves at least :data:`MIN_MOVEMENT_DEG`, moved to
where the arm's measured velocity took that sign and where it left it, so that it runs from
rest to rest as the arm really moved (later than the reference when the arm lags it).
Smoothness is measured on each movement's speed after a zero-phase low-pass at
:data:`SPEED_LOWPASS_HZ` (jerk is the speed's second derivative and grows with the encoder's
noise; the arm's own movements lie well below it).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from datetime import datetime

import numpy as np

from aanexo.progress.smoothness import (
    MIN_MOVEMENT_DEG,
    SPARC_FC_HZ,
    ldlj,
    lowpass,
    movements,
    sparc,
)
from aanexo.runtime.errors import SessionError
from aanexo.runtime.exits import CAUSE_END, STATE_NAMES
from aanexo.runtime.review import QUALITY_BITS, Recorded, to_result

#: The speed's low-pass before SPARC and LDLJ (Hz): SPARC's own largest cut-off.
SPEED_LOWPASS_HZ = SPARC_FC_HZ

#: The per-session table's columns: name (``J`` a joint, 1-based) → (what it is, unit). Per-joint
#: columns appear for the joints the sessions moved or adapted; ``_jJ`` names the joint.
COLUMNS: dict[str, tuple[str, str]] = {
    "session": ("the log's file name", ""),
    "date": ("the session's date (the log's start time)", ""),
    "started": ("the log's start time, ISO 8601", ""),
    "days": ("days since the first session of the report", "d"),
    "subject_id": ("the subject's id (the log's --subject file)", ""),
    "scenario": ("the scenario the session ran", ""),
    "complete_log": ("1 if the log was closed, 0 if its writer stopped first", ""),
    "session_min": ("time in session: the log's first to last tick", "min"),
    "tracking_min": ("time tracking (the lead-in and the run, before any stop)", "min"),
    "movements": ("movements of the lead joint measured", ""),
    "lambda_mean_jJ": ("λ, the controller's gain the fuzzy system set, mean", "1/s"),
    "assistance_pct_jJ": ("λ over its full-assistance value, mean", "%"),
    "full_assistance_pct": ("time at full assistance (no usable sEMG, calibration)", "%"),
    "effort_pct_jJ": ("the sEMG effort α of the joint's muscles, mean where usable", "%"),
    "robot_work_share_pct_jJ": (
        "the robot's share of the positive work (the person's from the observer)",
        "%",
    ),
    "support_torque_mean_nm_jJ": ("the robot's torque, mean magnitude", "N·m"),
    "support_torque_peak_nm_jJ": ("the robot's torque, largest magnitude", "N·m"),
    "person_torque_mean_nm_jJ": ("the person's torque (observer τ_ext), mean magnitude", "N·m"),
    "person_torque_peak_nm_jJ": ("the person's torque (observer τ_ext), largest magnitude", "N·m"),
    "person_work_j_jJ": ("the person's positive work (observer τ_ext)", "J"),
    "rom_deg_jJ": ("range of motion reached: largest minus smallest angle", "°"),
    "rom_reference_deg_jJ": ("the reference's range of motion", "°"),
    "error_rms_deg_jJ": ("tracking error, RMS", "°"),
    "error_max_deg_jJ": ("tracking error, largest magnitude", "°"),
    "sparc_jJ": ("smoothness SPARC, median over the movements (closer to 0: smoother)", ""),
    "ldlj_jJ": ("smoothness LDLJ, median over the movements (closer to 0: smoother)", ""),
    "emg_flagged_s": ("time tracking with any sEMG quality flag", "s"),
    "emg_flagged_pct": ("share of the tracking with any sEMG quality flag", "%"),
    "emg_flagged_s_FLAG": ("time tracking with that flag", "s"),
    "stop": ("why the session stopped (the supervisor's cause)", ""),
    "stop_category": ("the stop's category: 1 controlled, 0 torque removed at once", ""),
    "ended_early": ("1 if the session stopped before the end of its trajectory", ""),
    "stop_t_s": ("when the stop began, session time", "s"),
    "warnings": ("warnings and sEMG events the log holds", ""),
}

#: The per-movement table's columns.
MOVEMENT_COLUMNS: dict[str, tuple[str, str]] = {
    "session": ("the log's file name", ""),
    "date": ("the session's date", ""),
    "joint": ("the joint, 1-based", ""),
    "movement": ("the movement's number in the session, per joint, from 1", ""),
    "direction": ("+1 flexion (the joint's angle rising), −1 extension", ""),
    "t_start_s": ("session time of its start", "s"),
    "duration_s": ("its duration, rest to rest", "s"),
    "amplitude_deg": ("the angle it covered", "°"),
    "peak_speed_dps": ("its largest speed", "°/s"),
    "sparc": ("SPARC of its speed", ""),
    "ldlj": ("LDLJ of its speed", ""),
    "error_rms_deg": ("tracking error over it, RMS", "°"),
    "lambda_mean": ("λ over it, mean (adapted joints)", "1/s"),
    "robot_work_share_pct": ("the robot's share of the positive work over it", "%"),
    "support_torque_mean_nm": ("the robot's torque over it, mean magnitude", "N·m"),
    "person_torque_mean_nm": ("the person's torque over it, mean magnitude", "N·m"),
}


@dataclass
class Session:
    """One session measured: ``row`` (the per-session table's row), ``movements`` (one row a
    movement), the joints reported (0-based) and their names, what the log says of itself."""

    path: object
    subject_id: str
    started: datetime
    scenario: str
    row: dict
    movements: list[dict]
    joints: list[int]
    adapted: list[int]
    names: list[str]
    events: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def subject_id(rec: Recorded) -> str | None:
    """The subject's id the log records (``aanexo run --subject``), or None."""
    sid = str(rec.meta.get("subject_id", "")).strip()
    return sid or None


def started(rec: Recorded) -> datetime:
    """The session's start time from the log's ``started`` metadata."""
    return parse_started(rec.meta.get("started", ""), rec.path)


def parse_started(text, path) -> datetime:
    """A log's ``started`` metadata (``2025-01-06T09:00:00+0100``, as ``aanexo run`` writes it,
    or any ISO 8601 date and time) as a datetime; one line naming the log if it has none."""
    text = str(text or "").strip()
    if not text:
        raise SessionError(f"{path}: the log has no start time (metadata 'started')")
    try:
        return datetime.fromisoformat(text)
    except ValueError:
        pass
    try:
        return datetime.strptime(text, "%Y-%m-%dT%H:%M:%S%z")
    except ValueError:
        raise SessionError(
            f"{path}: metadata 'started': expected a date and time such as "
            f"2025-01-06T09:00:00+0100, got {text!r}"
        ) from None


def joint_names(rec: Recorded) -> list[str]:
    """``elbow (joint 4)`` a joint, the names from the log's model; ``joint J`` without one."""
    names: list[str] = []
    try:
        links = tomllib.loads(rec.model_text).get("links", []) if rec.model_text else []
        names = [str(x.get("joint", "")) for x in links]
    except (tomllib.TOMLDecodeError, AttributeError):
        names = []
    out = []
    for j in range(rec.n):
        nm = names[j].replace("_", " ") if j < len(names) and names[j] else ""
        out.append(f"{nm} (joint {j + 1})" if nm else f"joint {j + 1}")
    return out


def _work_share(tau: np.ndarray, th: np.ndarray, q: np.ndarray) -> float | None:
    """The robot's share (%) of the positive work of robot and person over a stretch, as
    :meth:`aanexo.sim.Result.sharing_metrics` counts it (torques held over a tick; the observer's
    estimate shifted back a tick)."""
    if len(q) < 2:
        return None
    dq = np.diff(q)
    w_robot = float(np.clip(tau[:-1] * dq, 0, None).sum())
    w_person = float(np.clip(th[:-1] * dq, 0, None).sum())
    total = w_robot + w_person
    return 100.0 * w_robot / total if total > 0 else None


def _stop(rec: Recorded) -> dict:
    """The stop: its cause (the events' words, else the ``cause`` column's code), category and
    time; the planned end or not."""
    tk = rec.ticks
    state = tk["state"]
    stopping = np.flatnonzero(state >= 2)
    if not len(stopping):
        return {
            "stop": "none recorded (the log ends while the session ran)",
            "stop_category": math.nan,
            "ended_early": 1,
            "stop_t_s": float(tk["t"][-1]),
        }
    k = int(stopping[0])
    code = int(tk["cause"][k]) if "cause" in tk and np.isfinite(tk["cause"][k]) else -1
    text, category = f"cause code {code}", math.nan
    for ev in rec.events:
        if ev.get("kind") == "stop" and ": " in str(ev.get("text", "")):
            why = str(ev["text"]).split(": ", 1)[1]
            if why.endswith(")") and "(category " in why:
                why, cat = why[:-1].rsplit(" (category ", 1)
                category = float(cat) if cat.isdigit() else math.nan
            text = why
            break
    return {
        "stop": text,
        "stop_category": category,
        "ended_early": int(code != CAUSE_END),
        "stop_t_s": float(tk["t"][k]),
    }


def measure(rec: Recorded) -> Session:
    """The session's row of the per-session table and its movements (:data:`COLUMNS`,
    :data:`MOVEMENT_COLUMNS`)."""
    sid = subject_id(rec)
    if sid is None:
        raise SessionError(
            f"{rec.path}: the log has no subject id (recorded without --subject SUBJECT.toml): "
            "it cannot be told whose session it is"
        )
    when = started(rec)
    tk = rec.ticks
    for name in ("t", "state", "q1", "q_d1", "qd1", "qd_d1", "tau1"):
        if name not in tk:
            raise SessionError(f"{rec.path}: the log's ticks have no '{name}' column")
    notes = []
    if not rec.complete:
        notes.append("the log was cut short (its writer stopped): read up to its last chunk")
    try:
        result = to_result(rec)
    except (ValueError, IndexError) as e:
        raise SessionError(f"{rec.path}: cannot read the session's tracking ({e})") from None
    if len(result.t) < 3:
        raise SessionError(f"{rec.path}: the session tracked for less than 3 ticks")
    m = result.metrics
    n = rec.n
    run = tk["state"] <= 1
    t = result.t
    fs = 1.0 / float(np.median(np.diff(t)))
    q, q_d, qd, qd_d, tau = result.q, result.q_d, result.qd, result.qd_d, result.tau
    has_observer = result.tau_ext is not None
    if has_observer:
        tau_ext = result.tau_ext
        th = np.vstack([tau_ext[1:], tau_ext[-1:]])  # τ_ext at k estimates the tick before
    else:
        notes.append("the log has no observer columns (tau_ext): the person's torque is unknown")
        tau_ext = th = np.full_like(tau, np.nan)
    adapted = list(result.adapted_joints)
    moving = [j for j in range(n) if math.degrees(np.ptp(q_d[:, j])) >= MIN_MOVEMENT_DEG]
    joints = sorted(set(moving) | set(adapted))
    lead = result.aan_joint if result.aan_joint in joints else (joints[0] if joints else None)
    full = rec.scenario.full_lambda(n)
    in_run = tk["state"][run] == 1

    row: dict = {
        "session": rec.path.name,
        "date": when.date().isoformat(),
        "started": when.isoformat(),
        "days": math.nan,
        "subject_id": sid,
        "scenario": str(rec.meta.get("scenario", rec.scenario.name)),
        "complete_log": int(rec.complete),
        "session_min": float(tk["t"][-1] - tk["t"][0]) / 60.0,
        "tracking_min": float(t[-1] - t[0]) / 60.0,
        "movements": 0,
    }
    for k, j in enumerate(adapted):
        lam = result.lambdas[:, k]
        usable = (result.assists[:, k] == 0) & np.isfinite(result.alphas[:, k])
        row[f"lambda_mean_j{j + 1}"] = float(lam.mean())
        row[f"assistance_pct_j{j + 1}"] = (
            100.0 * float(lam.mean() / full[j]) if full[j] > 0 else math.nan
        )
        row[f"effort_pct_j{j + 1}"] = (
            100.0 * float(result.alphas[usable, k].mean()) if usable.any() else math.nan
        )
    row["full_assistance_pct"] = 100.0 * float(m["full_assistance_fraction"])
    share = m["exo_work_share"]
    person_work = m["human_positive_work"]
    moves: list[dict] = []
    for j in joints:
        col = f"_j{j + 1}"
        row["robot_work_share_pct" + col] = (
            100.0 * share[j] if has_observer and share[j] is not None else math.nan
        )
        row["support_torque_mean_nm" + col] = float(np.mean(np.abs(tau[:, j])))
        row["support_torque_peak_nm" + col] = float(np.max(np.abs(tau[:, j])))
        row["person_torque_mean_nm" + col] = float(np.mean(np.abs(tau_ext[:, j])))
        row["person_torque_peak_nm" + col] = float(np.max(np.abs(tau_ext[:, j])))
        row["person_work_j" + col] = (
            float(person_work[j]) if has_observer and person_work[j] is not None else math.nan
        )
        row["rom_deg" + col] = math.degrees(float(np.ptp(q[:, j])))
        row["rom_reference_deg" + col] = math.degrees(float(np.ptp(q_d[:, j])))
        row["error_rms_deg" + col] = math.degrees(m["error_rms"][j])
        row["error_max_deg" + col] = math.degrees(max(-m["error_min"][j], m["error_max"][j]))
        # Movements: of the run only (the lead-in joins the trajectory from wherever the arm is).
        r0 = int(np.flatnonzero(in_run)[0]) if in_run.any() else len(t)
        vel = lowpass(qd[r0:, j], fs, SPEED_LOWPASS_HZ)
        segs = movements(qd_d[r0:, j], q_d[r0:, j], vel, fs)
        sp, lj = [], []
        for k, s in enumerate(segs):
            a, b = s.start + r0, s.stop + r0
            direction = 1 if q_d[b - 1, j] >= q_d[a, j] else -1
            speed = np.clip(direction * vel[s], 0.0, None)
            mv = {
                "session": rec.path.name,
                "date": row["date"],
                "joint": j + 1,
                "movement": k + 1,
                "direction": direction,
                "t_start_s": float(t[a]),
                "duration_s": float(t[b - 1] - t[a]),
                "amplitude_deg": math.degrees(float(np.ptp(q[a:b, j]))),
                "peak_speed_dps": math.degrees(float(speed.max())),
                "sparc": math.nan,
                "ldlj": math.nan,
                "error_rms_deg": math.degrees(float(np.sqrt(np.mean((q - q_d)[a:b, j] ** 2)))),
                "lambda_mean": (
                    float(result.lambdas[a:b, adapted.index(j)].mean())
                    if j in adapted
                    else math.nan
                ),
                "robot_work_share_pct": math.nan,
                "support_torque_mean_nm": float(np.mean(np.abs(tau[a:b, j]))),
                "person_torque_mean_nm": float(np.mean(np.abs(tau_ext[a:b, j]))),
            }
            if speed.max() > 0:
                mv["sparc"] = sparc(speed, fs)
                mv["ldlj"] = ldlj(speed, fs)
                sp.append(mv["sparc"])
                lj.append(mv["ldlj"])
            if has_observer:
                ws = _work_share(tau[a:b, j], th[a:b, j], q[a:b, j])
                mv["robot_work_share_pct"] = math.nan if ws is None else ws
            moves.append(mv)
        row["sparc" + col] = float(np.median(sp)) if sp else math.nan
        row["ldlj" + col] = float(np.median(lj)) if lj else math.nan
        if j == lead:
            row["movements"] = len(segs)
    q_bits = result.emg_quality.astype(int)
    dt = 1.0 / fs
    row["emg_flagged_s"] = float(np.count_nonzero(q_bits) * dt)
    row["emg_flagged_pct"] = 100.0 * float(np.mean(q_bits != 0))
    for name, bit in QUALITY_BITS.items():
        row[f"emg_flagged_s_{name.replace(' ', '_')}"] = float(np.count_nonzero(q_bits & bit) * dt)
    row.update(_stop(rec))
    row["warnings"] = sum(1 for ev in rec.events if ev.get("kind") in ("warning", "emg"))
    if not moves and joints:
        notes.append("no movement of at least 5° to measure smoothness on")
    return Session(
        path=rec.path,
        subject_id=sid,
        started=when,
        scenario=row["scenario"],
        row=row,
        movements=moves,
        joints=joints,
        adapted=adapted,
        names=joint_names(rec),
        events=list(rec.events),
        notes=notes,
    )


def state_name(code: float) -> str:
    """The supervisor's state by its number in the log."""
    k = int(code)
    return STATE_NAMES.get(k, str(k))
