"""Subject files: the person's own limits (``aanexo run … --subject SUBJECT.toml``,
``docs/runtime.md``), measured by their therapist, separate from the rig and the scenario.

.. code-block:: toml

    [subject]
    id = "S01"

    [[joints]]
    joint = 4
    rom_deg = [0, 110]       # the person's range of motion
    max_speed_dps = 60
    max_torque_nm = 5        # the most this person may be given on this joint

Each limit a joint gives narrows the model's: the soft and hard position limits, the velocity
limit and the torque cap are the intersection of model and subject (:func:`effective_limits`).
A joint the file does not list, and a limit it leaves out, keep the model's. A bad file is a
:class:`SubjectError` (a :class:`RigError`: exit status 2) naming the file and the field.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from aanexo._files import Table, decode, described, finite, number, parse_toml, read_toml
from aanexo.runtime.errors import SubjectError

BUNDLED_SUBJECTS = ("example",)
#: The limits a ``[[joints]]`` entry may give.
LIMIT_KEYS = ("rom_deg", "max_speed_dps", "max_torque_nm")

# --- the schema: one Table per table of the file ----------------------------------------------


class SubjectTable(Table):
    id: described(str, missing='id = "S01": who these limits are for')
    description: str = ""


class JointTable(Table):
    """One ``[[joints]]`` entry as written; a limit left out is None."""

    joint: described(int, missing="1-based, the model's joint")
    rom_deg: described(tuple[float, float], expected="[low, high] in degrees") | None = None
    max_speed_dps: number(gt=0, unit="deg/s") | None = None
    max_torque_nm: number(gt=0, unit="N*m") | None = None


class SubjectFile(Table, kw_only=True):
    subject: described(SubjectTable, missing='with id = "..."')
    joints: list[JointTable] = []


@dataclass(frozen=True)
class SubjectJoint:
    """One ``[[joints]]`` entry; a limit left out is None (the model's holds)."""

    joint: int  # 1-based
    index: int  # its place in the file's [[joints]], for messages
    rom_deg: tuple[float, float] | None = None
    max_speed_dps: float | None = None
    max_torque_nm: float | None = None

    def describe(self) -> str:
        parts = []
        if self.rom_deg is not None:
            parts.append(f"rom_deg={self.rom_deg[0]:g}..{self.rom_deg[1]:g}")
        if self.max_speed_dps is not None:
            parts.append(f"max_speed_dps={self.max_speed_dps:g}")
        if self.max_torque_nm is not None:
            parts.append(f"max_torque_nm={self.max_torque_nm:g}")
        return " ".join(parts)


@dataclass
class Subject:
    """A person's limits: their ``id`` and one :class:`SubjectJoint` a listed joint. ``text`` is
    the file as read (the session log attaches it)."""

    id: str
    joints: list[SubjectJoint] = field(default_factory=list)
    source: str = "<text>"
    text: str = ""
    description: str = ""

    @classmethod
    def load(cls, path: str | os.PathLike) -> Subject:
        """A subject file, or the bundled example by name (``example``)."""
        text, source = read_toml(path, BUNDLED_SUBJECTS, "subjects", SubjectError, "subject file")
        return cls.from_text(text, source=source)

    @classmethod
    def from_text(cls, text: str, source: str = "<text>") -> Subject:
        data = parse_toml(text, source, SubjectError)
        subject = _parse(data, source)
        subject.text = text
        return subject

    def joint(self, j: int) -> SubjectJoint | None:
        """The entry of joint ``j`` (1-based), or None."""
        return next((x for x in self.joints if x.joint == j), None)

    def check_model(self, dof: int) -> None:
        """Every joint the file lists is a joint of a ``dof``-joint model."""
        for x in self.joints:
            if not 1 <= x.joint <= dof:
                raise SubjectError(
                    f"{self.source}: joints[{x.index}].joint: the model has joints 1..{dof}, "
                    f"got {x.joint}"
                )

    def limits(self, model_limits) -> list[tuple[float, float, float, float]]:
        """The model's limits ``(lower, upper, velocity, effort)`` a joint (rad, rad/s, N*m; an
        n x 4 array such as :attr:`aanexo.Model.limits`) narrowed by the subject's: the
        intersection of the ranges of motion, the lower speed and the lower torque."""
        lim = _rows(model_limits, self.source)
        self.check_model(len(lim))
        out = []
        for j, (lo, hi, vel, eff) in enumerate(lim, start=1):
            x = self.joint(j)
            if x is not None and x.rom_deg is not None:
                a, b = (math.radians(v) for v in x.rom_deg)
                if not (max(lo, a) < min(hi, b)):
                    raise SubjectError(
                        f"{self.source}: joints[{x.index}].rom_deg: joint {j}'s range of motion "
                        f"{x.rom_deg[0]:g}..{x.rom_deg[1]:g} deg does not overlap the model's "
                        f"{math.degrees(lo):.4g}..{math.degrees(hi):.4g} deg"
                    )
                lo, hi = max(lo, a), min(hi, b)
            if x is not None and x.max_speed_dps is not None:
                vel = min(vel, math.radians(x.max_speed_dps))
            if x is not None and x.max_torque_nm is not None:
                eff = min(eff, x.max_torque_nm)
            out.append((lo, hi, vel, eff))
        return out

    def check_path(self, qs: np.ndarray, soft_margin_rad: float) -> None:
        """Refuse a trajectory (``T x n`` joint angles, rad) that leaves a joint's range of
        motion shrunk by the soft margin: a :class:`SubjectError` naming the joint, the angle it
        would reach and the range."""
        q = np.asarray(qs, dtype=float)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2:
            raise SubjectError(
                f"{self.source}: check_path: expected T x n joint angles, got shape {q.shape}"
            )
        margin = float(soft_margin_rad)
        for x in self.joints:
            if x.rom_deg is None:
                continue
            where = f"{self.source}: joints[{x.index}].rom_deg"
            if x.joint > q.shape[1]:
                raise SubjectError(
                    f"{where}: the trajectory has {q.shape[1]} joints, the file lists {x.joint}"
                )
            col = q[:, x.joint - 1]
            if col.size == 0:
                continue
            a, b = (math.radians(v) for v in x.rom_deg)
            lo, hi = a + margin, b - margin
            rom = (
                f"the range of motion {x.rom_deg[0]:g}..{x.rom_deg[1]:g} deg less the soft "
                f"margin ({math.degrees(lo):.4g}..{math.degrees(hi):.4g} deg)"
            )
            if not np.all(np.isfinite(col)):
                raise SubjectError(f"{where}: the trajectory of joint {x.joint} is not finite")
            low, high = float(col.min()), float(col.max())
            eps = 1e-9
            below, above = lo - low, high - hi
            if below > eps or above > eps:
                worst = low if below >= above else high
                raise SubjectError(
                    f"{where}: the trajectory takes joint {x.joint} to "
                    f"{math.degrees(worst):.1f} deg, outside {rom}"
                )

    def meta(self) -> dict[str, str]:
        """For the session log's metadata: the id and each listed joint's limits."""
        out = {"subject_id": self.id}
        for x in sorted(self.joints, key=lambda x: x.joint):
            out[f"subject_joint{x.joint}"] = x.describe()
        return out


def effective_limits(model, subject: Subject | None) -> list[tuple[float, float, float, float]]:
    """The limits ``(lower, upper, velocity, effort)`` a joint the session runs with: the
    model's (an :class:`aanexo.Model` or its n x 4 ``limits``), narrowed by the subject's.

    >>> from aanexo.model import Model
    >>> s = Subject.from_text('[subject]\\nid = "S01"\\n[[joints]]\\njoint = 4\\nmax_torque_nm = 5')
    >>> [round(x, 3) for x in effective_limits(Model.paper(), s)[3]]
    [-0.175, 2.618, 10.0, 5.0]
    >>> effective_limits(Model.paper(), None)[3][3]
    9.0
    """
    lim = getattr(model, "limits", model)
    if subject is None:
        return [tuple(r) for r in _rows(lim, "model")]
    return subject.limits(lim)


def _rows(limits, src: str) -> list[tuple[float, float, float, float]]:
    a = np.asarray(limits, dtype=float)
    if a.ndim != 2 or a.shape[1] != 4:
        raise SubjectError(
            f"{src}: expected one (lower, upper, velocity, effort) row a joint, got shape {a.shape}"
        )
    return [(float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in a]


def _parse(data: dict, src: str) -> Subject:
    """The subject file decoded, then what its schema cannot say: an id that is not blank,
    joints numbered from 1 and listed once, each giving a limit, each range of motion two finite
    angles, low < high."""
    f = decode(data, SubjectFile, src, SubjectError)
    if not f.subject.id.strip():
        raise SubjectError(f'{src}: subject.id: missing (id = "S01": who these limits are for)')
    joints: list[SubjectJoint] = []
    seen: dict[int, int] = {}
    for k, x in enumerate(f.joints):
        where = f"{src}: joints[{k}]"
        if x.joint < 1:
            raise SubjectError(f"{where}.joint: joints are numbered from 1, got {x.joint}")
        if all(getattr(x, key) is None for key in LIMIT_KEYS):
            raise SubjectError(f"{where}: gives no limit (expected: {', '.join(LIMIT_KEYS)})")
        if x.rom_deg is not None:
            lo, hi = (finite(v, f"{where}.rom_deg", SubjectError) for v in x.rom_deg)
            if not lo < hi:
                raise SubjectError(f"{where}.rom_deg: expected low < high, got [{lo:g}, {hi:g}]")
        if x.joint in seen:
            raise SubjectError(
                f"{where}.joint: joint {x.joint} already has joints[{seen[x.joint]}]"
            )
        seen[x.joint] = k
        joints.append(SubjectJoint(x.joint, k, x.rom_deg, x.max_speed_dps, x.max_torque_nm))
    return Subject(f.subject.id.strip(), joints, src, description=f.subject.description)
