"""Where the runtime's sEMG comes from. A source hands the loop the samples that have arrived
by a session time, with their session times; recorded and synthetic sEMG are played at the
loop's pace (live streams come through the same interface)."""

from __future__ import annotations

import numpy as np

from aanexo.scenario import PERSON_EMG, Scenario, ScenarioError


class EmgSource:
    """No sEMG: the controller gives full assistance throughout."""

    name = "none"
    fs = 0.0
    #: Samples the source's stamps show missing (a source without stamps loses none).
    lost = 0

    def start(self, origin: float) -> None:
        """The session's time 0 is ``origin`` on ``time.perf_counter``'s clock."""

    def take(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(samples, session times, stream time stamps)`` of the samples that arrived since
        the last call; the stamps are empty for a source without its own clock."""
        return _EMPTY, _EMPTY, _EMPTY

    def close(self) -> None:
        pass


_EMPTY = np.zeros(0)


class Played(EmgSource):
    """A recording played in real time: sample ``i`` arrives at ``i / fs`` s."""

    def __init__(self, samples: np.ndarray, fs: float, name: str):
        x = np.asarray(samples, dtype=float)
        # One channel plays one value a sample, as a live stream of one channel does.
        self.x = np.ascontiguousarray(x[:, 0] if x.ndim == 2 and x.shape[1] == 1 else x)
        self.fs = float(fs)
        self.name = name
        self.pos = 0

    def take(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        upto = min(len(self.x), int(np.floor(t * self.fs + 1e-9)) + 1)
        if upto <= self.pos:
            return _EMPTY, _EMPTY, _EMPTY
        k0, self.pos = self.pos, upto
        return self.x[k0:upto], np.arange(k0, upto) / self.fs, _EMPTY


class Live(EmgSource):
    """A live stream (Lab Streaming Layer): :class:`aanexo.emg.lsl.LslInlet`."""

    def __init__(self, spec: str, fs: float, channel, channels=None):
        from aanexo.emg.lsl import LslInlet

        self.inlet = LslInlet(spec, fs, channel, channels=channels)
        self.name, self.fs = self.inlet.name, self.inlet.fs
        self.rails = self.inlet.rails

    @property
    def received(self) -> int:
        return self.inlet.received

    @property
    def lost(self) -> int:
        """Samples the stream's stamps and count show missing so far (each stretch a GAP)."""
        return self.inlet.sample_clock.lost

    def start(self, origin: float) -> None:
        self.inlet.start(origin)

    def take(self, t: float):
        return self.inlet.take(t)

    def close(self) -> None:
        self.inlet.close()


class FromPerson(EmgSource):
    """The simulated person's muscles on the simulated motors (``emg.source = "person"``):
    sample ``i`` at ``i / fs`` s, fired by the person's last decision. The motors are attached
    when they exist (:meth:`attach`), with the lock their server holds while it handles frames."""

    def __init__(self, fs: float, channels: int):
        self.fs = float(fs)
        self.channels = channels
        self.name = "person"
        self.pos = 0
        self.sim = None
        self.lock = None

    def attach(self, sim, lock) -> None:
        self.sim, self.lock = sim, lock

    def take(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        upto = int(np.floor(t * self.fs + 1e-9)) + 1
        if self.sim is None or upto <= self.pos:
            return _EMPTY, _EMPTY, _EMPTY
        with self.lock:
            x = self.sim.person_emg(upto - self.pos)
        k0, self.pos = self.pos, upto
        x = x[:, 0] if self.channels == 1 else x
        return np.ascontiguousarray(x), np.arange(k0, upto) / self.fs, _EMPTY


def open_source(spec: str | None, sc: Scenario, built, duration: float, channel=None) -> EmgSource:
    """``none``, ``synthetic:N``, ``file:PATH``, ``lsl:NAME`` (``lsl:type=EMG``,
    ``lsl:source_id=ID``), or None for the scenario's own ``[emg]``."""
    from aanexo.assemble import emg_recording
    from aanexo.emg.recording import RecordingError

    wired = built.wiring
    several = built.controller.channels > 1
    if several and channel is not None:
        raise ScenarioError(
            "--emg-channel: the scenario names its channels in its [[aan]] tables "
            f"({', '.join(map(str, wired.specs))})"
        )
    if spec is not None and spec.startswith("lsl:"):
        if not sc.has_emg:
            raise ScenarioError(f"--emg {spec}: the scenario has no [emg] table")
        try:
            channels = wired.specs if several else None
            return Live(spec, float(sc.raw["emg"]["fs"]), channel, channels)
        except RecordingError as e:
            raise ScenarioError(f"--emg {e}") from None
    if spec is None:
        if not sc.has_emg:
            return EmgSource()
        if sc.raw["emg"]["source"] == PERSON_EMG:
            return FromPerson(built.emg_fs, built.controller.channels)
        return Played(built.emg, built.emg_fs, sc.raw["emg"]["source"])
    if spec == "none":
        return EmgSource()
    if spec.startswith("synthetic:") or spec.startswith("file:"):
        value = spec.split(":", 1)[1] if spec.startswith("file:") else spec
        if not sc.has_emg:
            raise ScenarioError(
                f"{sc.source}: --emg {spec}: the scenario has no [emg] table (no effort pipeline)"
            )
        raw = dict(sc.raw)
        raw["emg"] = {**sc.raw["emg"], "source": value}
        other = Scenario(sc.name, raw, sc.source, sc.base_dir)
        rec = emg_recording(other, duration, built.trajectory)
        if abs(rec.fs - built.emg_fs) > 1e-9 * rec.fs:
            raise ScenarioError(
                f"--emg {spec}: recorded at {rec.fs:g} Hz but the scenario's pipeline runs at "
                f"{built.emg_fs:g} Hz (set emg.fs to match)"
            )
        try:
            cols = [rec.channel_index(c) for c in wired.specs]
        except RecordingError as e:
            raise ScenarioError(f"--emg {spec}: {e}") from None
        return Played(rec.samples[:, cols].astype(float), rec.fs, spec)
    raise ScenarioError(f"--emg: expected none, synthetic:N, file:PATH or lsl:NAME, got '{spec}'")
