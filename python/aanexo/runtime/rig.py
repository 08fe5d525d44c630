"""Rig files: what hardware is on the bench (``docs/runtime.md``), separate from the scenario.

A rig names its CAN bus or buses, one motor per joint of the model (CAN id, motor model or
``kt``, direction, zero offset, brake), the safety settings and the runtime's rate and polling.
Everything is checked before anything is sent: a bad file is a :class:`RigError` naming the file
and the field.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from aanexo._files import read_text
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
SAFETY_DEFAULTS: dict[str, float] = {
    "watchdog_ms": 20,
    "comm_loss_ms": 50,
    "stop_ramp_s": 1.0,
    "soft_margin_deg": 5.0,
    "max_following_error_deg": 15.0,
    "overrun_streak": 25,
    "hold_kp": 20.0,
    "hold_kd": 2.0,
}
RUNTIME_DEFAULTS: dict[str, float] = {
    "rate_hz": 250.0,
    "fine_every": 1,
    "status_every": 4,
    "velocity_bandwidth_hz": 25.0,
}
INTEGER_KEYS = {"comm_loss_ms", "overrun_streak", "fine_every", "status_every"}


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

    def as_tuple(self) -> tuple:
        """The form the Rust runtime takes (0-based joint and bus)."""
        return (
            self.joint - 1,
            self.can_id,
            self.bus - 1,
            float(self.kt),
            float(self.rated_torque),
            float(self.direction),
            float(self.zero_deg),
            bool(self.brake),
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
        if str(path) in BUNDLED_RIGS:
            res = resources.files("aanexo.data").joinpath("rigs", f"{path}.toml")
            return cls.from_text(res.read_text("utf-8"), source=str(path))
        p = Path(path)
        if p.suffix.lower() != ".toml":
            raise RigError(f"{p}: expected a .toml rig file")
        return cls.from_text(read_text(p, RigError, "a rig file"), source=str(p))

    @classmethod
    def from_text(cls, text: str, source: str = "<text>") -> Rig:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise RigError(f"{source}: invalid TOML: {e}") from None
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
        safety = _settings(data.get("safety", {}), SAFETY_DEFAULTS, f"{src}: safety")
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
        return Rig(buses, motors, safety, runtime, str(rig_t.get("name", "")), src, emg=emg)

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

    def safety_tuple(self) -> tuple:
        s = self.safety
        return (
            s["watchdog_ms"] / 1000.0,
            int(s["comm_loss_ms"]),
            float(s["stop_ramp_s"]),
            math.radians(s["soft_margin_deg"]),
            math.radians(s["max_following_error_deg"]),
            int(s["overrun_streak"]),
            float(s["hold_kp"]),
            float(s["hold_kd"]),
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
    kt = m.get("kt", spec.get("kt"))
    if kt is None:
        raise RigError(
            f'{where}: missing kt: name the motor (model = "rmd-x8-v2", ...) or give kt '
            "(N*m/A, output side)"
        )
    rated = m.get("rated_torque", spec.get("rated_torque"))
    if rated is None:
        raise RigError(f"{where}.rated_torque: missing (needed with an explicit kt and no model)")
    for key, v in (("kt", kt), ("rated_torque", rated)):
        if not (math.isfinite(v) and v > 0):
            raise RigError(f"{where}.{key}: must be > 0, got {v}")
    direction = m.get("direction", 1)
    if direction not in (1, -1):
        raise RigError(f"{where}.direction: expected 1 or -1, got {direction}")
    bus = m.get("bus", 1)
    if not 1 <= bus <= n_buses:
        raise RigError(f"{where}.bus: expected 1..{n_buses} (the rig's buses), got {bus}")
    zero = float(m.get("zero_deg", 0.0))
    if not math.isfinite(zero):
        raise RigError(f"{where}.zero_deg: must be finite")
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
    )


def _settings(given, defaults: dict, where: str) -> dict:
    if not isinstance(given, dict):
        raise RigError(f"{where}: expected a table")
    out = dict(defaults)
    for key, v in given.items():
        if key not in defaults:
            raise RigError(f"{where}: unknown key '{key}' (expected: {', '.join(defaults)})")
        want = int if key in INTEGER_KEYS else NUM
        _check(v, want, f"{where}.{key}")
        if not (math.isfinite(v) and v > 0) and not (key == "soft_margin_deg" and v == 0):
            raise RigError(f"{where}.{key}: must be > 0, got {v}")
        out[key] = v
    return out
