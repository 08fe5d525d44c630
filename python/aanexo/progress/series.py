"""A subject's sessions as series: the metrics of the trend (:data:`METRICS`, what each is
called, its unit, the column of its spread, what a higher value means), each metric's values
over the sessions, and their trends (:func:`trends`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from aanexo.progress.metrics import Session
from aanexo.progress.trend import Trend, trend


@dataclass(frozen=True)
class Metric:
    """One metric of the trend: its column (``_jJ`` added per joint), its words and unit, the
    per-movement column of its spread, and what a higher value means."""

    key: str
    label: str
    unit: str
    higher: str
    per_joint: bool = True
    movement: str | None = None
    adapted_only: bool = False
    fmt: str = ".2f"
    #: The smallest span of a figure's axis, in the metric's unit: so that noise of a few
    #: hundredths is not drawn as a slope across the panel.
    span: float = 1.0

    def column(self, joint: int | None) -> str:
        return f"{self.key}_j{joint + 1}" if self.per_joint and joint is not None else self.key

    def _suffix(self, change: bool) -> str:
        if not self.unit:
            return ""
        if self.unit == "%":
            return " points" if change else " %"
        return self.unit if self.unit == "°" else f" {self.unit}"

    def value(self, x: float | None) -> str:
        """A value in the metric's unit: ``23.7 %``, ``0.81 N·m``, ``123.4°``."""
        if x is None or not math.isfinite(x):
            return "—"
        x = float(f"{x:{self.fmt}}") + 0.0  # no "-0.0"
        return f"{x:{self.fmt}}{self._suffix(False)}"

    def change(self, x: float | None) -> str:
        """A change, signed: ``-37.0 points`` (of a percentage), ``+0.45 N·m``."""
        if x is None or not math.isfinite(x):
            return "—"
        x = float(f"{x:{self.fmt}}") + 0.0  # no "-0.0"
        return f"{x:+{self.fmt}}{self._suffix(True)}"


#: The metrics of the trend, in the report's order.
METRICS = (
    Metric(
        "robot_work_share_pct",
        "the robot's share of the work",
        "%",
        "the robot did more of the work",
        movement="robot_work_share_pct",
        fmt=".1f",
        span=10.0,
    ),
    Metric(
        "support_torque_mean_nm",
        "the robot's support torque, mean",
        "N·m",
        "more support",
        movement="support_torque_mean_nm",
        span=0.2,
    ),
    Metric(
        "support_torque_peak_nm",
        "the robot's support torque, peak",
        "N·m",
        "a larger largest support torque",
        span=0.5,
    ),
    Metric(
        "lambda_mean",
        "λ, the controller's tracking gain",
        "1/s",
        "stiffer tracking: more assistance",
        movement="lambda_mean",
        adapted_only=True,
        span=1.0,
    ),
    Metric(
        "person_torque_mean_nm",
        "the person's own torque, mean",
        "N·m",
        "the person pushed harder",
        movement="person_torque_mean_nm",
        span=0.2,
    ),
    Metric(
        "person_work_j",
        "the person's positive work",
        "J",
        "the person moved the arm more",
        fmt=".1f",
        span=1.0,
    ),
    Metric(
        "effort_pct",
        "the person's sEMG effort",
        "%",
        "more muscle activity",
        adapted_only=True,
        fmt=".1f",
        span=10.0,
    ),
    Metric(
        "rom_deg",
        "range of motion reached",
        "°",
        "a larger range",
        movement="amplitude_deg",
        fmt=".1f",
        span=10.0,
    ),
    Metric(
        "error_rms_deg",
        "tracking error, RMS",
        "°",
        "further from the reference",
        movement="error_rms_deg",
        span=1.0,
    ),
    Metric("sparc", "smoothness, SPARC", "", "smoother", movement="sparc", span=0.5),
    Metric("ldlj", "smoothness, LDLJ", "", "smoother", movement="ldlj", span=2.0),
    Metric(
        "session_min",
        "time in session",
        "min",
        "a longer session",
        per_joint=False,
        fmt=".1f",
        span=5.0,
    ),
    Metric(
        "emg_flagged_pct",
        "time with a sEMG quality flag",
        "%",
        "more doubtful sEMG",
        per_joint=False,
        fmt=".1f",
        span=5.0,
    ),
)
#: The metrics the summary's first lines are about: who did the work.
HEADLINE = ("robot_work_share_pct", "person_torque_mean_nm")

FUGL_MEYER_CAVEAT = (
    "These are measurements of the sessions, not a clinical score. Robot-measured kinematics "
    "agree with clinical scales such as the Fugl-Meyer assessment across patients (e.g. "
    "Bosecker et al. 2010; Krebs et al. 2014) but follow the changes within one patient far less "
    "well; and the robot's share of the work and the person's torque depend on the exercise, the "
    "controller's settings and the rig as much as on the person. Compare sessions of one "
    "exercise on one rig, and read a change here as a change in how this person and the robot "
    "shared that exercise."
)


def aware(t: datetime) -> datetime:
    """``t`` with a time zone (a naive one taken as local time)."""
    return t if t.tzinfo is not None else t.astimezone()


def joints(sessions: list[Session]) -> list[int]:
    """The joints any session moved or adapted (0-based)."""
    return sorted({j for s in sessions for j in s.joints})


def names(sessions: list[Session]) -> dict[int, str]:
    out: dict[int, str] = {}
    for s in sessions:
        for j, nm in enumerate(s.names):
            out.setdefault(j, nm)
    return out


def metrics_for(sessions: list[Session], joint: int | None) -> list[Metric]:
    adapted = {j for s in sessions for j in s.adapted}
    if joint is None:
        return [m for m in METRICS if not m.per_joint]
    return [m for m in METRICS if m.per_joint and (not m.adapted_only or joint in adapted)]


def values(sessions: list[Session], column: str) -> np.ndarray:
    return np.array([as_number(s.row.get(column)) for s in sessions], dtype=float)


def as_number(x) -> float:
    """``x`` as a float; NaN for None, text or anything else that is not a number."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def trends(sessions: list[Session]) -> dict[str, Trend | None]:
    """Every metric's trend by its column (``robot_work_share_pct_j4``, ``session_min``)."""
    days = values(sessions, "days")
    out: dict[str, Trend | None] = {}
    for j in [None, *joints(sessions)]:
        for m in metrics_for(sessions, j):
            col = m.column(j)
            out[col] = trend(days, values(sessions, col))
    return out


def capital(text: str) -> str:
    """The first letter in capitals, when it has one (λ stays λ)."""
    return text[0].upper() + text[1:] if text[:1].isascii() else text
