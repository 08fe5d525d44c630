"""Live sEMG over Lab Streaming Layer (pylsl): an inlet the runtime reads, and an outlet that
plays a recording in real time (``aanexo emg stream``).

Delsys Trigno, Noraxon, Cometa, OpenBCI, BITalino and most research amplifiers publish over LSL.
The inlet resolves exactly one stream by name, type or source id (several matches are refused,
each named by source id and host), picks one channel by index or label, refuses a nominal rate
other than the pipeline's, and pulls chunks in a thread. Each sample keeps its LSL time stamp
(clock-synchronised by liblsl, kept monotonic) and gets a session time from the sample count
(:class:`SampleClock`): ``1/fs`` after the one before it, unless its stamp is later than the count
says by more than the stream's own measured jitter allows (samples were lost): there the session
time skips the missing samples, so the pipeline flags the gap. (liblsl's de-jittering is off: it
smooths a lost stretch away.) Session times are the stamps minus the offset between LSL's clock and
the session's, measured at start. Tests keep discovery on this machine with an ``LSLAPICFG`` file
(``tests/data/lsl_api.cfg``).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from aanexo.emg.recording import RecordingError, channel_index

KEYS = ("name", "type", "source_id")
# After the first stream that matches, how long to listen for others (two multicast waves).
CONFIRM_S = 1.0

# Lost samples (SampleClock). While it measures the stream's jitter (the first WARMUP_S), a stamp
# later than the count says by more than GAP_TOLERANCE_S is a gap; afterwards, by more than
# JITTER_FACTOR times the largest lateness seen (forgotten over JITTER_MEMORY_S) plus
# GAP_MARGIN_SAMPLES periods. The count's clock follows the stamps' floor: down at once, up at
# most DRIFT (an amplifier's clock a little slower than its nominal rate), the session time
# paying back the difference at most SLEW of a period per sample.
GAP_TOLERANCE_S = 0.02
WARMUP_S = 1.0
JITTER_FACTOR = 2.0
JITTER_MEMORY_S = 60.0
GAP_MARGIN_SAMPLES = 2.0
DRIFT = 1e-3
SLEW = 1e-2


def parse_spec(spec: str) -> tuple[str, str]:
    """``lsl:NAME``, ``lsl:type=EMG``, ``lsl:source_id=ID`` → (property, value)."""
    body = spec.split(":", 1)[1] if spec.startswith("lsl:") else spec
    key, eq, value = body.partition("=")
    if not eq:
        key, value = "name", body
    if key not in KEYS or not value:
        raise RecordingError(f"{spec}: expected lsl:NAME, lsl:type=TYPE or lsl:source_id=ID")
    return key, value


def _describe(info) -> str:
    return (
        f"{info.name()} (type {info.type()}, {info.channel_count()} ch, "
        f"{info.nominal_srate():g} Hz, source_id '{info.source_id()}' on {info.hostname()})"
    )


def channel_labels(info) -> list[str]:
    """The stream's channel labels from its metadata, or ``ch1``… when it has none."""
    labels = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty() and len(labels) < info.channel_count():
        labels.append(ch.child_value("label") or f"ch{len(labels) + 1}")
        ch = ch.next_sibling()
    return (
        labels
        if len(labels) == info.channel_count()
        else [f"ch{k + 1}" for k in range(info.channel_count())]
    )


def channel_rails(info) -> list[tuple[float, float] | None]:
    """Per channel, the amplifier's range from the metadata: ``<physical_min>`` and
    ``<physical_max>`` of each ``<channel>`` (the names EDF uses; LSL has no standard field for
    it, and ``aanexo emg stream`` writes these), or None where a channel does not state both."""
    out: list[tuple[float, float] | None] = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty() and len(out) < info.channel_count():
        try:
            lo, hi = float(ch.child_value("physical_min")), float(ch.child_value("physical_max"))
            out.append((lo, hi) if lo < hi else None)
        except ValueError:
            out.append(None)
        ch = ch.next_sibling()
    return out + [None] * (info.channel_count() - len(out))


def resolve(spec: str, timeout: float = 5.0, confirm: float = CONFIRM_S):
    """The one stream a spec names. A :class:`RecordingError` naming what was looked for and
    what streams exist when there is none, and naming every match (source id, host) when there
    are several: taking one of them silently could drive the controller from another amplifier,
    another person or a forgotten replay. After the first match it listens ``confirm`` s more
    for others."""
    import pylsl

    key, value = parse_spec(spec)
    found = pylsl.resolve_byprop(key, value, minimum=1, timeout=timeout)
    if not found:
        seen = pylsl.resolve_streams(wait_time=min(1.0, timeout))
        names = ", ".join(_describe(s) for s in seen) or "none"
        raise RecordingError(
            f"{spec}: no LSL stream with {key} = '{value}' within {timeout:g} s "
            f"(streams seen: {names})"
        )
    # A resolve returns at the first answer; the others may answer a moment later.
    more = pylsl.resolve_byprop(key, value, minimum=len(found) + 1, timeout=confirm)
    unique = {s.uid(): s for s in [*found, *more]}
    if len(unique) > 1:
        listed = "; ".join(_describe(s) for s in unique.values())
        hint = (
            "give each outlet its own source id"
            if key == "source_id"
            else "take one with lsl:source_id=ID, or stop the others"
        )
        raise RecordingError(
            f"{spec}: {len(unique)} LSL streams match {key} = '{value}': {listed}; {hint}"
        )
    return found[0]


class SampleClock:
    """Session times on the sample count for a stream's LSL stamps, with lost samples found.

    Each sample is ``1/fs`` after the one before it. Its stamp's lateness against that count
    (its stamp minus its count time, less the floor of that difference: the stream's own latency
    and clock offset) is the outlet's jitter — a driver that stamps at push time, the clock
    synchronisation — while it stays within what the stream has shown; a lateness beyond
    ``JITTER_FACTOR`` times the largest seen (over the last ``JITTER_MEMORY_S``) plus
    ``GAP_MARGIN_SAMPLES`` periods is samples lost: the session time skips them (the pipeline
    then sees a step of more than 1.5 periods and flags a GAP). With exact stamps (an amplifier's
    sample clock) a gap of three samples is found. The first ``WARMUP_S`` measure the jitter:
    then only a lateness over ``GAP_TOLERANCE_S`` counts. The floor follows the stamps down at
    once and up at most ``DRIFT`` (an amplifier's clock slower than its nominal rate), and the
    session time closes on it at most ``SLEW`` of a period per sample, so it tracks the stamps.
    """

    def __init__(self, fs: float):
        self.fs = float(fs)
        self.period = 1.0 / self.fs
        self.n = 0
        self.time = 0.0  # the last sample's session time (on the stamps' clock)
        self.floor = 0.0  # the stamps' floor minus the count's times
        #: The largest lateness seen (s), slowly forgotten.
        self.jitter = 0.0
        #: Samples found missing, and in how many gaps.
        self.lost = 0
        self.gaps = 0
        self.decay = math.exp(-self.period / JITTER_MEMORY_S)
        self.warmup = round(WARMUP_S * self.fs)

    def tolerance(self) -> float:
        """The lateness (s) above which the next sample counts as coming after lost ones."""
        if self.n < self.warmup:
            return GAP_TOLERANCE_S
        return JITTER_FACTOR * self.jitter + GAP_MARGIN_SAMPLES * self.period

    def __call__(self, stamps) -> np.ndarray:
        out = np.empty(len(stamps))
        p = self.period
        slew, drift = SLEW * p, DRIFT * p
        for i, s in enumerate(np.asarray(stamps, dtype=float).tolist()):
            if self.n == 0:
                self.time, self.floor = s, 0.0
            else:
                catch = min(max(self.floor, -slew), slew)
                self.floor -= catch
                t = self.time + p + catch
                late = s - t
                self.floor = min(late, self.floor + drift)
                late -= self.floor
                if late > self.tolerance():
                    missing = max(1, round(late / p))
                    self.lost += missing
                    self.gaps += 1
                    t += missing * p
                else:
                    self.jitter = max(late, self.jitter * self.decay)
                self.time = t
            self.n += 1
            out[i] = self.time
        return out


class LslInlet:
    """One channel of an LSL stream, pulled in a background thread.

    :meth:`take` returns ``(samples, session_times, lsl_stamps)`` of the samples due by a session
    time, in order, each once; the session times are the ones the pipeline checks for gaps.
    ``fs`` is checked against the stream's nominal rate."""

    def __init__(self, spec: str, fs: float, channel=None, timeout: float = 5.0, channels=None):
        import pylsl

        info = resolve(spec, timeout)
        rate = info.nominal_srate()
        if rate <= 0:
            raise RecordingError(f"{spec}: {_describe(info)} has an irregular rate; need {fs:g} Hz")
        if abs(rate - fs) > 1e-6 * fs:
            raise RecordingError(
                f"{spec}: the stream runs at {rate:g} Hz but the sEMG pipeline at {fs:g} Hz "
                f"(set emg.fs = {rate:g} in the scenario; aanexo does not resample)"
            )
        self.name = f"lsl:{info.name()}"
        self.fs = float(rate)
        flags = pylsl.proc_clocksync | pylsl.proc_monotonize
        self.inlet = pylsl.StreamInlet(info, max_buflen=60, processing_flags=flags)
        self.inlet.open_stream(timeout=timeout)
        full = self.inlet.info(timeout)  # with the metadata a resolve does not carry
        self.labels = channel_labels(full)
        self.channel = 0 if channel is None else channel_index(self.labels, channel, spec)
        #: Several channels (labels or indices, in the controller's order): rows of them.
        self.columns = (
            None if channels is None else [channel_index(self.labels, c, spec) for c in channels]
        )
        #: The channel's rails from the stream's metadata, or None (several channels: None).
        self.rails = channel_rails(full)[self.channel] if channels is None else None
        self.clock = pylsl.local_clock
        self.offset = self._offset()
        self.origin = 0.0
        self.pending: deque = deque()
        self.lock = threading.Lock()
        self.stop_evt = threading.Event()
        self.received = 0
        #: Session times from the stamps and the count; its ``lost`` and ``gaps`` count what the
        #: stamps show missing, its ``jitter`` is the stream's measured jitter.
        self.sample_clock = SampleClock(self.fs)
        self.thread = threading.Thread(target=self._pull, daemon=True, name="lsl-inlet")
        self.thread.start()

    def _offset(self) -> float:
        """LSL's clock minus the monotonic clock (the smallest of a few tight readings)."""
        best, off = np.inf, 0.0
        for _ in range(15):
            a = time.perf_counter()
            lsl = self.clock()
            b = time.perf_counter()
            if b - a < best:
                best, off = b - a, lsl - 0.5 * (a + b)
        return off

    def start(self, origin: float) -> None:
        """Session time 0 is ``origin`` on the monotonic clock (``time.perf_counter``)."""
        self.origin = origin
        self.offset = 0.9 * self.offset + 0.1 * self._offset()

    def _pull(self) -> None:
        while not self.stop_evt.is_set():
            try:
                # Wait for one sample, then take whatever else is there (a pull_chunk with a
                # timeout would wait for a full buffer or the whole timeout).
                first, stamp = self.inlet.pull_sample(timeout=0.02)
                if first is None:
                    continue
                chunk, stamps = self.inlet.pull_chunk(timeout=0.0)
                chunk, stamps = [first, *chunk], [stamp, *stamps]
            except Exception:  # noqa: BLE001 - a lost stream: liblsl recovers, we keep trying
                time.sleep(0.05)
                continue
            if stamps:
                pick = self.channel if self.columns is None else self.columns
                x = np.asarray(chunk, dtype=float)[:, pick]
                raw = np.asarray(stamps, dtype=float)
                regular = self.sample_clock(raw)
                with self.lock:
                    self.pending.append((x, raw, regular))
                    self.received += len(stamps)

    def take(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with self.lock:
            parts = list(self.pending)
            self.pending.clear()
        if not parts:
            return _EMPTY, _EMPTY, _EMPTY
        x, raw, regular = (np.concatenate([p[k] for p in parts]) for k in range(3))
        session = regular - self.offset - self.origin
        due = session <= t + 1e-9
        if not due.all():  # a sample stamped in the future waits for its tick
            with self.lock:
                self.pending.appendleft((x[~due], raw[~due], regular[~due]))
            x, raw, session = x[due], raw[due], session[due]
        return x, session, raw

    def close(self) -> None:
        self.stop_evt.set()
        self.thread.join(timeout=1.0)
        self.inlet.close_stream()


_EMPTY = np.zeros(0)


@dataclass
class StreamFault:
    """A fault an outlet plays (``--fault``): ``gap`` drops the samples (a hole in the time
    stamps), ``pause`` sends nothing and then goes on where it stopped, ``nan`` sends NaN,
    ``flat`` repeats one value (an electrode off)."""

    kind: str
    at: float
    length: float

    @classmethod
    def parse(cls, spec: str) -> StreamFault:
        try:
            kind, _, rest = spec.partition("@")
            at, _, length = rest.partition(":")
            if kind in ("gap", "pause", "nan", "flat"):
                return cls(kind, float(at), float(length))
        except ValueError:
            pass
        raise RecordingError(f"--fault: expected gap|pause|nan|flat@T:SECONDS, got '{spec}'")


def play(
    samples: np.ndarray,
    fs: float,
    name: str,
    stype: str = "EMG",
    chunk_ms: float = 10.0,
    loop: bool = False,
    faults: list[StreamFault] | None = None,
    labels: list[str] | None = None,
    stop: threading.Event | None = None,
    sent: list | None = None,
    rails: list[tuple[float, float] | None] | None = None,
    source_id: str | None = None,
) -> int:
    """Play ``samples`` (shape ``(n, channels)``) on an LSL outlet in real time, a chunk every
    ``chunk_ms``; returns how many samples were pushed. ``sent`` (a list) collects
    ``(first index, chunk)`` of every chunk pushed, for tests. ``rails`` (per channel, or None)
    go into the metadata as ``physical_min`` / ``physical_max``. The source id is
    ``aanexo-NAME`` unless ``source_id`` says otherwise."""
    import pylsl

    x = np.atleast_2d(np.asarray(samples, dtype=float))
    if x.shape[0] == 1 and x.shape[1] > 1:
        x = x.T
    n, m = x.shape
    info = pylsl.StreamInfo(name, stype, m, fs, pylsl.cf_double64, source_id or f"aanexo-{name}")
    chans = info.desc().append_child("channels")
    for k in range(m):
        c = chans.append_child("channel")
        c.append_child_value("label", labels[k] if labels else f"ch{k + 1}")
        c.append_child_value("unit", "V")
        c.append_child_value("type", "EMG")
        if rails and rails[k] is not None:
            c.append_child_value("physical_min", repr(float(rails[k][0])))
            c.append_child_value("physical_max", repr(float(rails[k][1])))
    outlet = pylsl.StreamOutlet(info, chunk_size=max(1, int(round(chunk_ms * fs / 1000))))
    faults = faults or []
    t0, lsl0 = time.perf_counter(), pylsl.local_clock()
    pos = 0  # next sample of the recording
    clock = 0.0  # stream time of the next sample (a pause holds it, a gap skips it)
    pushed = 0
    paused_until = -1.0
    while stop is None or not stop.is_set():
        now = time.perf_counter() - t0
        due = int(np.floor(now * fs)) + 1
        start = int(round(clock * fs))
        if due > start:
            k = due - start
            for f in faults:
                if f.kind == "pause" and f.at <= now < f.at + f.length:
                    paused_until = f.at + f.length
            if now < paused_until:
                time.sleep(chunk_ms / 1000)
                continue
            idx = (pos + np.arange(k)) % n if loop else pos + np.arange(min(k, n - pos))
            if not len(idx):
                break
            chunk = x[idx].copy()
            t_chunk = (start + np.arange(len(idx))) / fs
            keep = np.ones(len(idx), dtype=bool)
            for f in faults:
                inside = (t_chunk >= f.at) & (t_chunk < f.at + f.length)
                if f.kind == "gap":
                    keep &= ~inside
                elif f.kind == "nan":
                    chunk[inside] = np.nan
                elif f.kind == "flat":
                    chunk[inside] = x[int(f.at * fs) % n]
            if keep.any():
                # Each sample stamped at its own time on the stream's clock, as an amplifier
                # with a sample clock does: a late push (this thread held up) is no gap, and a
                # dropped stretch is one, wherever it falls in a chunk.
                stamps = (lsl0 + t_chunk[keep]).tolist()
                outlet.push_chunk(chunk[keep].tolist(), stamps)
                if sent is not None:
                    sent.append((int(idx[keep][0]), chunk[keep]))
                pushed += int(keep.sum())
            pos += len(idx)
            clock = (start + len(idx)) / fs
            if not loop and pos >= n:
                break
        time.sleep(chunk_ms / 1000)
    del outlet
    return pushed
