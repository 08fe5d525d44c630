"""Rig files: what hardware is on the bench (``docs/runtime.md``), separate from the scenario.

A rig names its CAN bus or buses, one motor per joint of the model (CAN id, motor model or
``kt``, direction, zero offset, brake), the safety settings and the runtime's rate and polling.
Everything is checked before anything is sent: a bad file is a :class:`RigError` naming the file,
the field and the allowed range. A named motor model bounds ``kt`` (within 10 %) and
``rated_torque`` (at most the model's); the safety settings have bounds, some in ticks of the
rate in use (:meth:`Rig.check_rate`, at load with the rig's own rate and again for ``--rate``).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from aanexo import _core
from aanexo._files import finite, parse_toml, read_toml
from aanexo.runtime.errors import RigError


def motor_models() -> dict[str, dict[str, Any]]:
    """The motor models a rig can name (``data/motors.toml``)."""
    text = resources.files("aanexo.data").joinpath("motors.toml").read_text("utf-8")
    return tomllib.loads(text)


BUNDLED_RIGS = ("paper-x8",)
NUM = (int, float)
BUS_KEYS = {"interface": str, "channel": (str, int), "bitrate": int, "options": dict}
MOTOR_KEYS = {
    "joint": int,
    "can_id": int,
    "model": str,
    "kt": NUM,
    "rated_torque": NUM,
    "direction": int,
    "zero_deg": NUM,
    "brake": bool,
    "bus": int,
}
#: A named model's ``kt`` may be replaced by a measured one this close to it (a fraction).
KT_TOLERANCE = 0.10
#: Without a model name: the largest rated torque (N*m) and the range of Kt (N*m/A) accepted.
MAX_RATED_TORQUE = 100.0
KT_RANGE = (0.05, 50.0)
#: The rig file's defaults, from the one table in Rust (``SafetyConfig::defaults``,
#: ``RuntimeConfig::paper``); docs/runtime.md lists them.
SAFETY_DEFAULTS: dict[str, float] = _core.rig_defaults()["safety"]
#: ``[safety]`` keys without a number for a default: ``rest_pose_deg`` (one angle a joint; by
#: default the model's zero, moved inside the soft limits: see :meth:`Rig.safety_config`).
SAFETY_LISTS = ("rest_pose_deg",)
RUNTIME_DEFAULTS: dict[str, float] = _core.rig_defaults()["runtime"]
INTEGER_KEYS = {"comm_loss_ms", "overrun_streak", "fine_every", "status_every"}
#: Fixed bounds: key -> (low, low included, high, high included). Bounds in ticks are in
#: :meth:`Rig.check_rate` (the rate may come from ``aanexo run --rate``).
MAX_COMM_LOSS_MS = 200
BOUNDS: dict[str, tuple[float, bool, float, bool]] = {
    "stop_ramp_s": (0.0, False, 5.0, True),
    "soft_margin_deg": (0.0, True, 45.0, False),
    "max_following_error_deg": (0.0, False, 45.0, True),
    "hold_kp": (0.0, True, 500.0, True),
    "hold_kd": (0.0, True, 50.0, True),
    "lower_speed_dps": (1.0, True, 30.0, True),
}
UNITS = {
    "stop_ramp_s": " s",
    "soft_margin_deg": " deg",
    "max_following_error_deg": " deg",
    "hold_kp": " N*m/rad",
    "hold_kd": " N*m*s/rad",
    "lower_speed_dps": " deg/s",
}


@dataclass
class Bus:
    interface: str
    channel: str | int
    bitrate: int = 1_000_000
    options: dict = field(default_factory=dict)


@dataclass
class Motor:
    joint: int  # 1-based
    can_id: int
    kt: float
    rated_torque: float
    model: str = ""
    direction: int = 1
    zero_deg: float = 0.0
    brake: bool = False
    bus: int = 1  # 1-based index into the rig's buses
    family: str = ""  # the named model's family ("X8"), for the 0xB5 cross-check

    def as_config(self) -> dict[str, Any]:
        """The motor as the Rust runtime takes it (0-based joint and bus)."""
        return {
            "joint": self.joint - 1,
            "can_id": self.can_id,
            "bus": self.bus - 1,
            "kt": float(self.kt),
            "rated_torque": float(self.rated_torque),
            "direction": float(self.direction),
            "zero_deg": float(self.zero_deg),
            "brake": bool(self.brake),
        }

    def check_reported_model(self, text: str) -> str | None:
        """A one-line problem when the motor's 0xB5 model string (``"X8V2"``, ``"X8-Pro"``,
        ``"X8-sim"``) names another motor family than the rig's ``model``; None when it agrees,
        when the rig names no model, or when the string names no family this can read.

        >>> m = Motor(4, 4, 2.09, 9.0, "rmd-x8-v2", family="X8")
        >>> m.check_reported_model("X8-sim") is None
        True
        >>> print(m.check_reported_model("X10-100"))  # doctest: +ELLIPSIS
        joint 4 (CAN id 4): the motor reports model 'X10-100', an X10, but the rig names ...
        """
        if not self.model or not self.family or not isinstance(text, str):
            return None
        reported = _family(text)
        if reported is None or reported == _family(self.family):
            return None
        shown = text.replace("\0", "").strip()
        return (
            f"joint {self.joint} (CAN id {self.can_id}): the motor reports model '{shown}', "
            f"an {reported}, but the rig names {self.model} (an {self.family})"
        )


@dataclass
class Rig:
    buses: list[Bus]
    motors: list[Motor]
    safety: dict[str, float]
    runtime: dict[str, float]
    name: str = ""
    source: str = "<text>"
    text: str = ""
    #: The amplifier on this bench: ``rails`` and the electrode's ``noise_floor``; they take the
    #: place of the scenario's ``[emg]`` values.
    emg: dict = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Rig:
        """A rig file, or a bundled rig by name (``paper-x8``)."""
        text, source = read_toml(path, BUNDLED_RIGS, "rigs", RigError, "rig file")
        return cls.from_text(text, source=source)

    @classmethod
    def from_text(cls, text: str, source: str = "<text>") -> Rig:
        data = parse_toml(text, source, RigError)
        rig = cls._parse(data, source)
        rig.text = text
        return rig

    @staticmethod
    def _parse(data: dict, src: str) -> Rig:
        known = {"rig", "bus", "buses", "motors", "safety", "runtime", "emg"}
        for k in data:
            if k not in known:
                raise RigError(f"{src}: unknown table [{k}] (expected: {', '.join(sorted(known))})")
        if "bus" in data and "buses" in data:
            raise RigError(f"{src}: give [bus] or [[buses]], not both")
        raw_buses = data.get("buses", [data["bus"]] if "bus" in data else None)
        if not raw_buses or not isinstance(raw_buses, list):
            raise RigError(f"{src}: missing [bus] (or [[buses]]): interface, channel, bitrate")
        buses = [
            _bus(b, f"{src}: {'buses' if 'buses' in data else 'bus'}", k, len(raw_buses))
            for k, b in enumerate(raw_buses)
        ]
        raw_motors = data.get("motors")
        if not raw_motors or not isinstance(raw_motors, list):
            raise RigError(f"{src}: missing [[motors]] (one per joint)")
        table = motor_models()
        motors = [
            _motor(m, f"{src}: motors[{k}]", table, len(buses)) for k, m in enumerate(raw_motors)
        ]
        seen_joint: dict[int, int] = {}
        seen_id: dict[tuple[int, int], int] = {}
        for k, m in enumerate(motors):
            if m.joint in seen_joint:
                raise RigError(
                    f"{src}: motors[{k}].joint: joint {m.joint} already has "
                    f"motors[{seen_joint[m.joint]}]"
                )
            seen_joint[m.joint] = k
            key = (m.bus, m.can_id)
            if key in seen_id:
                raise RigError(
                    f"{src}: motors[{k}].can_id: duplicate CAN id {m.can_id} on bus {m.bus} "
                    f"(motors[{seen_id[key]}] has it)"
                )
            seen_id[key] = k
        safety = _settings(data.get("safety", {}), SAFETY_DEFAULTS, f"{src}: safety", len(motors))
        runtime = _settings(data.get("runtime", {}), RUNTIME_DEFAULTS, f"{src}: runtime")
        emg = data.get("emg", {})
        if not isinstance(emg, dict) or set(emg) - {"rails", "noise_floor"}:
            raise RigError(f"{src}: [emg]: expected rails = [low, high] and noise_floor only")
        if "rails" in emg and not (
            isinstance(emg["rails"], list)
            and len(emg["rails"]) == 2
            and all(isinstance(v, NUM) and not isinstance(v, bool) for v in emg["rails"])
            and emg["rails"][0] < emg["rails"][1]
        ):
            raise RigError(f"{src}: emg.rails: expected [low, high] with low < high")
        if "noise_floor" in emg and not (
            isinstance(emg["noise_floor"], NUM) and emg["noise_floor"] >= 0
        ):
            raise RigError(f"{src}: emg.noise_floor: expected a number >= 0")
        rig_t = data.get("rig", {})
        if not isinstance(rig_t, dict) or set(rig_t) - {"name", "description"}:
            raise RigError(f"{src}: [rig]: expected name and description only")
        rig = Rig(buses, motors, safety, runtime, str(rig_t.get("name", "")), src, emg=emg)
        rig.check_rate(runtime["rate_hz"])
        return rig

    def check_rate(self, rate_hz: float) -> None:
        """Every bound of the ``[safety]`` and ``[runtime]`` settings at ``rate_hz`` (the rig's
        own rate, or ``aanexo run --rate``): a :class:`RigError` naming the file, the field and
        the allowed range at that rate."""
        src, s, r = self.source, self.safety, self.runtime
        try:
            rate = float(rate_hz)
        except (TypeError, ValueError, OverflowError):
            rate = math.nan
        if not (math.isfinite(rate) and rate > 0):
            raise RigError(f"{src}: runtime.rate_hz: must be > 0 Hz, got {rate_hz}")
        tick_ms = 1000.0 / rate
        at = f"at {rate:g} Hz"

        def ticks(k: int) -> str:
            return f"{k * tick_ms:.3g} ms ({k} ticks {at})"

        comm = s["comm_loss_ms"]
        if not 3 * tick_ms <= comm <= MAX_COMM_LOSS_MS:
            raise RigError(
                f"{src}: safety.comm_loss_ms: must be from {ticks(3)} to {MAX_COMM_LOSS_MS} ms, "
                f"got {comm}"
            )
        wd = s["watchdog_ms"]
        if not 2 * tick_ms <= wd < comm:
            raise RigError(
                f"{src}: safety.watchdog_ms: must be from {ticks(2)} to below "
                f"safety.comm_loss_ms ({comm} ms), got {wd}"
            )
        slew = s["torque_slew_ms"]
        if not 2 * tick_ms <= slew <= 1000:
            raise RigError(
                f"{src}: safety.torque_slew_ms: must be from {ticks(2)} to 1000 ms, got {slew}"
            )
        half_s = max(1, int(rate / 2))
        if not 1 <= s["overrun_streak"] <= half_s:
            raise RigError(
                f"{src}: safety.overrun_streak: must be from 1 to {half_s} (half a second of "
                f"ticks {at}), got {s['overrun_streak']}"
            )
        for key in ("fine_every", "status_every"):
            if not 1 <= r[key] <= rate:
                raise RigError(
                    f"{src}: runtime.{key}: must be from 1 to {int(rate)} ticks (once a second "
                    f"{at}), got {r[key]}"
                )
        bw, top = r["velocity_bandwidth_hz"], rate / math.pi
        if not 0 < bw < top:
            raise RigError(
                f"{src}: runtime.velocity_bandwidth_hz: must be > 0 and below {top:.4g} Hz "
                f"(rate / pi {at}), got {bw}"
            )

    def safety_config(self, limits) -> dict[str, Any]:
        """The ``[safety]`` settings in SI units for the runtime, with the rest pose resolved
        against ``limits``: one ``(lower, upper, velocity, effort)`` a joint (rad, rad/s, N*m),
        the model's limits or the subject's within them (:func:`aanexo.runtime.subject.
        effective_limits`).

        The rest pose is ``rest_pose_deg`` or, by default, the model's zero moved inside the soft
        limits ``[lower + soft_margin, upper - soft_margin]``; a given one outside them is a
        :class:`RigError` naming the joint. The lowering speed is ``lower_speed_dps``, or the
        slowest joint's velocity limit when that is lower."""
        src, s = self.source, self.safety
        lim = [tuple(float(x) for x in row) for row in limits]
        if any(len(row) != 4 for row in lim):
            raise RigError(f"{src}: safety_config: expected (lower, upper, velocity, effort) rows")
        margin = math.radians(s["soft_margin_deg"])
        given = s.get("rest_pose_deg")
        if given is not None and len(given) != len(lim):
            raise RigError(
                f"{src}: safety.rest_pose_deg: expected {len(lim)} angles (one a joint), "
                f"got {len(given)}"
            )
        rest = []
        for j, (lo, hi, _, _) in enumerate(lim):
            a, b = lo + margin, hi - margin
            span = f"{math.degrees(lo):.4g}..{math.degrees(hi):.4g} deg"
            if not a <= b:
                raise RigError(
                    f"{src}: safety.soft_margin_deg: joint {j + 1}'s range {span} is narrower "
                    f"than twice the margin ({s['soft_margin_deg']} deg)"
                )
            if given is None:
                rest.append(min(max(0.0, a), b))
                continue
            q = math.radians(given[j])
            if not a <= q <= b:
                raise RigError(
                    f"{src}: safety.rest_pose_deg[{j}]: joint {j + 1} at {given[j]} deg is "
                    f"outside its soft limits {math.degrees(a):.4g}..{math.degrees(b):.4g} deg "
                    f"({span} less soft_margin_deg)"
                )
            rest.append(q)
        lower = math.radians(s["lower_speed_dps"])
        slowest = min((v for _, _, v, _ in lim), default=lower)
        return {
            "watchdog_s": s["watchdog_ms"] / 1000.0,
            "comm_loss_ms": int(s["comm_loss_ms"]),
            "stop_ramp_s": float(s["stop_ramp_s"]),
            "soft_margin": margin,
            "max_following_error": math.radians(s["max_following_error_deg"]),
            "overrun_streak": int(s["overrun_streak"]),
            "hold_kp": float(s["hold_kp"]),
            "hold_kd": float(s["hold_kd"]),
            "lower_speed": min(lower, slowest),
            "rest_pose": rest,
            "torque_slew_s": s["torque_slew_ms"] / 1000.0,
        }

    def check_model(self, dof: int) -> None:
        """Every joint of a ``dof``-joint model has exactly one motor."""
        for k, m in enumerate(self.motors):
            if not 1 <= m.joint <= dof:
                raise RigError(
                    f"{self.source}: motors[{k}].joint: the model has joints 1..{dof}, "
                    f"got {m.joint}"
                )
        missing = sorted(set(range(1, dof + 1)) - {m.joint for m in self.motors})
        if missing:
            raise RigError(
                f"{self.source}: motors: no motor for joint(s) {', '.join(map(str, missing))} "
                f"of the {dof}-joint model"
            )


def _check(value, t, where: str):
    types = t if isinstance(t, tuple) else (t,)
    if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
        names = {
            str: "a string",
            int: "an integer",
            float: "a number",
            bool: "true or false",
            dict: "a table",
        }
        want = " or ".join(dict.fromkeys(names[x] for x in types))
        raise RigError(f"{where}: expected {want}, got {type(value).__name__}")


def _bus(b, where: str, k: int, count: int) -> Bus:
    where = f"{where}[{k}]" if count > 1 or where.endswith("buses") else where
    if not isinstance(b, dict):
        raise RigError(f"{where}: expected a table")
    for key in b:
        if key not in BUS_KEYS:
            raise RigError(f"{where}: unknown key '{key}' (expected: {', '.join(BUS_KEYS)})")
    for key in ("interface", "channel"):
        if key not in b:
            raise RigError(f"{where}.{key}: missing")
    for key, t in BUS_KEYS.items():
        if key in b:
            _check(b[key], t, f"{where}.{key}")
    bitrate = b.get("bitrate", 1_000_000)
    if not 10_000 <= bitrate <= 1_000_000:
        raise RigError(f"{where}.bitrate: expected 10000..1000000 bit/s, got {bitrate}")
    return Bus(b["interface"], b["channel"], bitrate, dict(b.get("options", {})))


def _motor(m, where: str, table: dict, n_buses: int) -> Motor:
    if not isinstance(m, dict):
        raise RigError(f"{where}: expected a table")
    for key in m:
        if key not in MOTOR_KEYS:
            raise RigError(f"{where}: unknown key '{key}' (expected: {', '.join(MOTOR_KEYS)})")
    for key, t in MOTOR_KEYS.items():
        if key in m:
            _check(m[key], t, f"{where}.{key}")
    for key in ("joint", "can_id"):
        if key not in m:
            raise RigError(f"{where}.{key}: missing")
    if not 1 <= m["can_id"] <= 32:
        raise RigError(f"{where}.can_id: expected 1..32, got {m['can_id']}")
    spec: dict[str, Any] = {}
    if "model" in m:
        if m["model"] not in table:
            raise RigError(
                f"{where}.model: unknown motor '{m['model']}' "
                f"(known: {', '.join(table)}; or give kt)"
            )
        spec = table[m["model"]]
    for key in ("kt", "rated_torque"):
        if key in m:
            v = _finite(m[key], f"{where}.{key}")
            if not v > 0:
                raise RigError(f"{where}.{key}: must be > 0, got {m[key]}")
    if spec:
        name = m["model"]
        kt = float(spec["kt"])
        if "kt" in m:
            lo, hi = kt * (1 - KT_TOLERANCE), kt * (1 + KT_TOLERANCE)
            if not lo <= m["kt"] <= hi:
                raise RigError(
                    f"{where}.kt: must be within {KT_TOLERANCE * 100:g} % of {name}'s {kt:g} N*m/A "
                    f"({lo:.4g}..{hi:.4g}), got {m['kt']}; for another motor drop model and "
                    "give its kt and rated_torque"
                )
            kt = float(m["kt"])
        rated = float(spec["rated_torque"])
        if "rated_torque" in m:
            if not m["rated_torque"] <= rated:
                raise RigError(
                    f"{where}.rated_torque: must be > 0 and at most {name}'s {rated:g} N*m, "
                    f"got {m['rated_torque']}"
                )
            rated = float(m["rated_torque"])
    else:
        if "kt" not in m:
            raise RigError(
                f'{where}: missing kt: name the motor (model = "rmd-x8-v2", ...) or give kt '
                "(N*m/A, output side)"
            )
        if "rated_torque" not in m:
            raise RigError(
                f"{where}.rated_torque: missing (needed with an explicit kt and no model)"
            )
        kt, rated = float(m["kt"]), float(m["rated_torque"])
        if not KT_RANGE[0] <= kt <= KT_RANGE[1]:
            raise RigError(
                f"{where}.kt: must be from {KT_RANGE[0]:g} to {KT_RANGE[1]:g} N*m/A (output "
                f"side), got {m['kt']}"
            )
        if not rated <= MAX_RATED_TORQUE:
            raise RigError(
                f"{where}.rated_torque: must be > 0 and at most {MAX_RATED_TORQUE:g} N*m, "
                f"got {m['rated_torque']}"
            )
    direction = m.get("direction", 1)
    if direction not in (1, -1):
        raise RigError(f"{where}.direction: expected 1 or -1, got {direction}")
    bus = m.get("bus", 1)
    if not 1 <= bus <= n_buses:
        raise RigError(f"{where}.bus: expected 1..{n_buses} (the rig's buses), got {bus}")
    zero = _finite(m.get("zero_deg", 0.0), f"{where}.zero_deg")
    return Motor(
        m["joint"],
        m["can_id"],
        float(kt),
        float(rated),
        m.get("model", ""),
        direction,
        zero,
        m.get("brake", False),
        bus,
        str(spec.get("family", "")),
    )


def _finite(v, where: str) -> float:
    return finite(v, where, RigError)


def _range(lo: float, lo_in: bool, hi: float, hi_in: bool, unit: str) -> str:
    return (
        f"{'from' if lo_in else 'above'} {lo:g}{unit} {'to' if hi_in else 'to below'} {hi:g}{unit}"
    )


def _settings(given, defaults: dict, where: str, n_motors: int = 0) -> dict:
    if not isinstance(given, dict):
        raise RigError(f"{where}: expected a table")
    lists = SAFETY_LISTS if defaults is SAFETY_DEFAULTS else ()
    out: dict[str, Any] = dict(defaults)
    out.update(dict.fromkeys(lists))
    for key, v in given.items():
        if key in lists:
            out[key] = _angles(v, f"{where}.{key}", n_motors)
            continue
        if key not in defaults:
            known = ", ".join([*defaults, *lists])
            raise RigError(f"{where}: unknown key '{key}' (expected: {known})")
        want = int if key in INTEGER_KEYS else NUM
        _check(v, want, f"{where}.{key}")
        x = _finite(v, f"{where}.{key}")
        if key in BOUNDS:
            lo, lo_in, hi, hi_in = BOUNDS[key]
            if not ((lo <= x if lo_in else lo < x) and (x <= hi if hi_in else x < hi)):
                span = _range(lo, lo_in, hi, hi_in, UNITS.get(key, ""))
                raise RigError(f"{where}.{key}: must be {span}, got {v}")
        elif not x > 0:
            raise RigError(f"{where}.{key}: must be > 0, got {v}")
        out[key] = v
    return out


def _angles(v, where: str, n: int) -> list[float]:
    """One finite angle (degrees) a joint."""
    if not isinstance(v, list) or not all(
        isinstance(x, NUM) and not isinstance(x, bool) for x in v
    ):
        raise RigError(f"{where}: expected a list of numbers (degrees, one a joint)")
    if len(v) != n:
        raise RigError(f"{where}: expected {n} angles (one a joint), got {len(v)}")
    return [_finite(x, f"{where}[{k}]") for k, x in enumerate(v)]


_FAMILY = re.compile(r"(?<![A-Z0-9])X(\d{1,2})(?!\d)")
#: MyActuator's RMD-X families: a string naming none of them is not read as a disagreement.
FAMILIES = ("X2", "X4", "X6", "X8", "X10", "X12", "X15")


def _family(text: str) -> str | None:
    """The motor family a model string names (``"X8V2"`` and ``"RMD-X8-Pro"`` -> ``"X8"``),
    or None."""
    found = _FAMILY.search(text.replace("\0", "").strip().upper())
    family = f"X{int(found.group(1))}" if found else None
    return family if family in FAMILIES else None
