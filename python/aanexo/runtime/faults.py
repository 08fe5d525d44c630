"""Faults injected on purpose (``--fault``), for dry runs and tests: a motor's (silent, an error,
a stuck encoder, a frozen fine angle) into simulated motors, and the loop's own (a NaN torque,
an exception)."""

from __future__ import annotations

from dataclasses import dataclass

from aanexo.scenario import ScenarioError


@dataclass
class Fault:
    """A fault injected on simulated motors (``--fault``), for dry runs and tests."""

    kind: str  # silent, error, stuck, frozen, nan, exception
    motor: int  # 1-based (0 for the loop's own faults)
    at: float
    bits: int = 0x0010

    MOTOR_KINDS = ("silent", "error", "stuck", "frozen")

    @classmethod
    def parse(cls, spec: str) -> Fault:
        """``silent:M@T``, ``error:M@T[:BITS]``, ``stuck:M@T``, ``frozen:M@T`` (only the 0x92
        angle stops), ``nan@T``, ``exception@T``."""
        try:
            head, _, rest = spec.partition("@")
            kind, _, motor = head.partition(":")
            at, _, bits = rest.partition(":")
            if kind in ("nan", "exception") and not motor:
                return cls(kind, 0, float(at))
            if kind in cls.MOTOR_KINDS:
                return cls(kind, int(motor), float(at), int(bits, 0) if bits else 0x0010)
        except ValueError:
            pass
        raise ScenarioError(
            f"--fault: expected silent:M@T, error:M@T[:BITS], stuck:M@T, frozen:M@T, nan@T or "
            f"exception@T, got '{spec}'"
        )

    @property
    def on_motor(self) -> bool:
        return self.kind in self.MOTOR_KINDS

    def apply(self, sim, n_motors: int) -> None:
        """Inject a motor fault into simulated motors (the loop's own faults are not theirs)."""
        if not self.on_motor:
            return
        if not 1 <= self.motor <= n_motors:
            raise ScenarioError(f"--fault: no motor {self.motor} (1..{n_motors})")
        kw = {
            "silent": "silent_at",
            "error": "error_at",
            "stuck": "stuck_at",
            "frozen": "frozen_at",
        }[self.kind]
        extra = {"error_bits": self.bits} if self.kind == "error" else {}
        sim.set_fault(self.motor - 1, **{kw: self.at}, **extra)


class InjectedFault(RuntimeError):
    """The exception ``--fault exception@T`` raises inside the loop."""
