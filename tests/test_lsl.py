"""Live sEMG over Lab Streaming Layer: an outlet inside the test plays a recording, the runtime
on simulated motors takes it. Discovery stays on this machine (``conftest.py``)."""

from __future__ import annotations

import socket
import threading
import time
import uuid

import numpy as np
import pytest
from test_runtime import RIG, rig, scenario

from aanexo import _core
from aanexo.cli import main
from aanexo.emg import MuscleEffort, RecordingError, synthetic
from aanexo.emg.lsl import LslInlet, SampleClock, StreamFault, play
from aanexo.fuzzy import load_fis
from aanexo.runtime.log import read_log
from aanexo.runtime.prepare import prepare
from aanexo.runtime.session import Session


class Outlet:
    """An LSL outlet playing a recording in a thread, for the length of a ``with``."""

    def __init__(
        self,
        x: np.ndarray,
        fs: float,
        faults=(),
        rails=None,
        labels=None,
        name=None,
        source_id=None,
    ):
        self.name = name or f"aanexo-test-{uuid.uuid4().hex[:8]}"
        self.x, self.fs, self.faults, self.rails = x, fs, list(faults), rails
        self.labels = labels
        self.source_id = source_id
        self.sent: list = []
        self.stop = threading.Event()

    def __enter__(self):
        self.thread = threading.Thread(
            target=play,
            args=(
                self.x,
                self.fs,
                self.name,
                "EMG",
                10.0,
                False,
                self.faults,
                self.labels,
                self.stop,
                self.sent,
                self.rails,
            ),
            kwargs={"source_id": self.source_id},
            daemon=True,
        )
        self.thread.start()
        time.sleep(0.3)
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(timeout=5)


def test_no_stream_is_exit_2_naming_what_was_looked_for(tmp_path, capsys):
    rec = synthetic(1, 30.0)
    p = tmp_path / "rig.toml"
    p.write_text(RIG)
    with Outlet(rec.samples, rec.fs) as other:
        status = main(
            [
                "run",
                "paper-aan-s1",
                "--rig",
                str(p),
                "--motors",
                "sim",
                "--emg",
                "lsl:nobody-streams-this",
                "--log",
                "none",
                "--set",
                "controller.theta=2.0",
            ]
        )
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("aanexo: error")]
    assert status == 2 and len(err) == 1
    assert "name = 'nobody-streams-this'" in err[0] and other.name in err[0]


def test_the_streams_stated_rails_reach_the_pipeline_unless_the_scenario_gives_its_own():
    rec = synthetic(2, 5.0)
    with Outlet(rec.samples, rec.fs, rails=[(-2.5, 2.5)]) as out:
        p = prepare(scenario("paper-aan-s2"), rig(), duration=2.0)
        s = Session(p, motors="sim", emg=f"lsl:{out.name}", log=None, status=None)
        s.emg.close()
        assert s.p.scenario.raw["emg"]["rails"] == [-2.5, 2.5]
        assert any("rails [-2.5, 2.5] from the stream" in w for w in s.p.warnings)
        own = prepare(scenario("paper-aan-s2", **{"emg.rails": [-1.0, 1.0]}), rig(), duration=2.0)
        s = Session(own, motors="sim", emg=f"lsl:{out.name}", log=None, status=None)
        s.emg.close()
        assert s.p.scenario.raw["emg"]["rails"] == [-1.0, 1.0]


def test_a_live_session_logs_every_sample_and_alpha_lambda_recompute_from_the_log(tmp_path):
    rec = synthetic(2, 30.0)
    faults = [StreamFault.parse("gap@2.0:0.2"), StreamFault.parse("pause@3.5:0.6")]
    sc = scenario("paper-aan-s2", **{"emg.calibration_s": 1.0})
    with Outlet(rec.samples, rec.fs, faults) as out:
        p = prepare(sc, rig(), duration=5.5)
        s = Session(p, motors="sim", emg=f"lsl:{out.name}", log=tmp_path / "s.mcap", status=None)
        summary = s.run()
    assert summary.exit_status == 0
    log = read_log(tmp_path / "s.mcap")
    emg = log["topics"]["/emg"]
    x = np.concatenate([m["samples"] for m in emg])
    times = np.concatenate([m["times"] for m in emg])
    # Exactly what the outlet sent, in order, none twice: a run of its chunks.
    sent = np.concatenate([c[:, 0] for _, c in out.sent])
    first = int(np.flatnonzero(sent == x[0])[0])
    assert np.array_equal(x, sent[first : first + len(x)])
    # Every sample received up to the last tick is in the log (the rest came after it).
    after = sum(len(p[0]) for p in s.emg.inlet.pending)
    assert len(x) + after == s.emg.received
    ticks = log["topics"]["/tick"]
    t = np.array([r["t"] for r in ticks])
    alpha = np.array([np.nan if r["alpha"] is None else r["alpha"] for r in ticks])
    lam = np.array([r["lambda"] for r in ticks])
    assist = np.array([r["assist"] for r in ticks])
    # alpha offline from the logged samples and stamps, with the scenario's pipeline.
    e = sc.raw["emg"]
    pipe = MuscleEffort(
        2000.0, band=tuple(e["band"]), window_s=e["window_s"], calibration_s=e["calibration_s"]
    ).pipeline()
    _, _, _, a_off, _, q_off = pipe.push(x, times)
    per_tick = np.array([len(m["samples"]) for m in emg])
    tick_of_msg = np.searchsorted(t, [m["t"] for m in emg])
    last = np.cumsum(per_tick) - 1
    for k, i in zip(tick_of_msg, last, strict=True):
        assert alpha[k] == pytest.approx(a_off[i], abs=1e-12)
    # lambda: the fuzzy system at (e4, 100 alpha) wherever the effort was trusted.
    fis = load_fis("paper")
    e4 = np.array([r["q4"] - r["q_d4"] for r in ticks])
    used = assist == 0
    assert used.sum() > 200
    lam_off = fis.evaluate(np.column_stack([e4[used], 100 * alpha[used]]))
    assert np.allclose(lam[used], np.ravel(lam_off), atol=1e-12, rtol=0)
    # The dropped stretch is flagged (a gap in the stamps) once, with full assistance; the
    # samples' session times skip it (0.2 s).
    gap = _one_gap_flag(log)
    assert (lam[gap] == 15).all() and s.emg.inlet.sample_clock.gaps == 1
    assert np.sum(np.diff(times) > 0.1) == 1
    # The paused outlet: the ticks between the last samples before the pause and the first
    # after it (by when they arrived, however late a loaded machine hands them over) have full
    # assistance once stale_s has passed; then the fuzzy λ is back.
    arrived = np.array([m["t"] for m in emg])
    k = int(np.argmax(np.diff(arrived)))
    last_before, first_after = arrived[k], arrived[k + 1]
    assert 0.5 < first_after - last_before < 1.0, (last_before, first_after)
    stale_s = 0.05
    silent = (t > last_before + stale_s + 0.005) & (t < first_after)
    assert silent.sum() > 100
    assert (lam[silent] == 15).all() and (assist[silent] & _core.ASSIST_EMG_FAULT).all()
    assert (lam[t > first_after + 0.3] < 15).any()
    # beta came through the pause: not reset, never lowered (the effort resumes against the
    # maximum it had, raised only by clean samples; the recomputation above checks those).
    beta = np.array([np.nan if r["beta"] is None else r["beta"] for r in ticks])
    b = beta[np.isfinite(beta)]
    assert (np.diff(b) >= 0).all() and beta[t >= first_after][0] >= beta[t <= last_before][-1] > 0
    kinds = [ev["text"] for ev in log["topics"]["/events"] if ev["kind"] == "emg"]
    assert any("no samples" in k for k in kinds) and any("samples again" in k for k in kinds)


def _run_with(tmp_path, spec: str) -> int:
    p = tmp_path / "rig.toml"
    p.write_text(RIG)
    return main(
        [
            "run",
            "paper-aan-s1",
            "--rig",
            str(p),
            "--motors",
            "sim",
            "--emg",
            spec,
            "--log",
            "none",
            "--duration",
            "0.5",
            "--set",
            "controller.theta=2.0",
        ]
    )


def test_several_streams_of_one_name_are_refused_listing_each(tmp_path, capsys):
    """Two amplifiers (or an amplifier and a forgotten replay) publishing the same name: taking
    either silently could drive the exoskeleton from the wrong person's muscle."""
    rec = synthetic(1, 10.0)
    tag = uuid.uuid4().hex[:6]
    with (
        Outlet(rec.samples, rec.fs, source_id=f"amp-A-{tag}") as a,
        Outlet(rec.samples, rec.fs, name=a.name, source_id=f"amp-B-{tag}"),
    ):
        status = _run_with(tmp_path, f"lsl:{a.name}")
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("aanexo: error")]
    assert status == 2 and len(err) == 1, err
    host = socket.gethostname()
    for sid in (f"amp-A-{tag}", f"amp-B-{tag}"):
        assert f"source_id '{sid}' on {host}" in err[0], err[0]
    assert f"name = '{a.name}'" in err[0] and "lsl:source_id=" in err[0]


def test_source_id_takes_only_that_stream_and_refuses_a_shared_one(tmp_path, capsys):
    rec = synthetic(2, 10.0)
    tag = uuid.uuid4().hex[:6]
    with (
        Outlet(rec.samples, rec.fs, source_id=f"amp-A-{tag}") as a,
        Outlet(rec.samples, rec.fs, name=a.name, source_id=f"amp-B-{tag}", rails=[(-3.0, 3.0)]),
        Outlet(rec.samples, rec.fs, source_id=f"dup-{tag}") as c,
        Outlet(rec.samples, rec.fs, name=c.name, source_id=f"dup-{tag}"),
    ):
        inlet = LslInlet(f"lsl:source_id=amp-B-{tag}", rec.fs, timeout=3.0)
        try:
            assert inlet.rails == (-3.0, 3.0)  # B's metadata: B's stream, not A's
            assert inlet.inlet.info().source_id() == f"amp-B-{tag}"
        finally:
            inlet.close()
        with pytest.raises(RecordingError, match=f"2 LSL streams match source_id = 'dup-{tag}'"):
            LslInlet(f"lsl:source_id=dup-{tag}", rec.fs, timeout=3.0)
        status = _run_with(tmp_path, f"lsl:source_id=dup-{tag}")
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("aanexo: error")]
    assert status == 2 and len(err) == 1 and err[0].count(f"source_id 'dup-{tag}'") >= 2, err


class JitteredOutlet:
    """An outlet that stamps each chunk as a driver that stamps at push time does: a chunk every
    10 ms, every sample of it late by the same random delay (up to ``late_s``), at the stream's
    own rate otherwise; ``drop``, pairs (first, count), leaves samples out (lost stretches)."""

    def __init__(self, fs: float, seconds: float, late_s: float, drop=(), seed=0):
        self.name = f"aanexo-test-{uuid.uuid4().hex[:8]}"
        self.fs, self.n, self.late_s, self.drop = fs, int(seconds * fs), late_s, drop
        self.rng = np.random.default_rng(seed)
        self.stop = threading.Event()

    def _run(self):
        import pylsl

        info = pylsl.StreamInfo(self.name, "EMG", 1, self.fs, pylsl.cf_double64, self.name)
        outlet = pylsl.StreamOutlet(info)
        x = 0.1 * self.rng.standard_normal(self.n)
        keep = np.ones(self.n, bool)
        for first, count in self.drop:
            keep[first : first + count] = False
        t0, lsl0, pos = time.perf_counter(), pylsl.local_clock(), 0
        while pos < self.n and not self.stop.is_set():
            due = min(self.n, int((time.perf_counter() - t0) * self.fs))
            if due > pos:
                idx = np.arange(pos, due)[keep[pos:due]]
                late = self.rng.uniform(0.0, self.late_s)
                if len(idx):
                    outlet.push_chunk(x[idx, None].tolist(), (lsl0 + idx / self.fs + late).tolist())
                pos = due
            time.sleep(0.01)
        time.sleep(0.3)
        del outlet

    def __enter__(self):
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        time.sleep(0.3)
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(timeout=5)


def _gap_flags(outlet, fs: float, seconds: float):
    """The stream through the inlet and the pipeline, as the runtime passes them (the inlet's
    session times to the effort pipeline): the GAP-flagged samples and the inlet."""
    inlet = LslInlet(f"lsl:{outlet.name}", fs, timeout=3.0)
    inlet.start(time.perf_counter())
    pipe = MuscleEffort(fs).pipeline()
    quality, times = [], []
    try:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            time.sleep(0.05)
            x, t, _ = inlet.take(np.inf)
            if len(x):
                quality.append(pipe.push(np.ascontiguousarray(x), t)[5])
                times.append(t)
    finally:
        inlet.close()
    q, t = np.concatenate(quality), np.concatenate(times)
    return np.flatnonzero(q & _core.EMG_GAP), t, inlet


def test_short_gaps_from_an_outlet_with_exact_stamps_are_flagged():
    """40 samples lost at 2 kHz (20 ms) were spliced silently (issue 15), and so were 38 and 5.
    Each is a GAP in the pipeline, at the first sample after it, the session time skipping
    exactly the samples lost."""
    fs = 2000.0
    missing = [5, 38, 40]
    drop = [(int(at * fs), m) for at, m in zip((2.6, 3.2, 3.8), missing, strict=True)]
    with JitteredOutlet(fs, 4.4, late_s=0.0, drop=drop) as out:
        gaps, t, inlet = _gap_flags(out, fs, 4.6)
    assert len(gaps) == 3, gaps
    steps = (t[gaps] - t[gaps - 1]) * fs
    np.testing.assert_allclose(steps, np.array(missing) + 1, atol=0.01)
    assert inlet.sample_clock.lost == sum(missing) and inlet.sample_clock.gaps == 3


def test_a_clean_stream_with_push_jitter_is_not_flagged_but_a_gap_in_it_is():
    fs = 2000.0
    with (
        JitteredOutlet(fs, 4.0, late_s=0.004, seed=1) as clean,
        JitteredOutlet(fs, 4.0, late_s=0.004, drop=[(int(3.2 * fs), 40)], seed=2) as lossy,
    ):
        out = {}
        th = [
            threading.Thread(target=lambda k=k, o=o: out.update({k: _gap_flags(o, fs, 4.3)}))
            for k, o in (("clean", clean), ("lossy", lossy))
        ]
        for x in th:
            x.start()
        for x in th:
            x.join()
    (clean_gaps, _, clean_inlet), (lossy_gaps, _, lossy_inlet) = out["clean"], out["lossy"]
    assert len(clean_gaps) == 0 and len(lossy_gaps) == 1, (clean_gaps, lossy_gaps)
    assert 0.002 < clean_inlet.sample_clock.jitter <= 0.004
    # The jitter of the first sample after the gap may count as up to 8 samples more lost.
    assert 40 <= lossy_inlet.sample_clock.lost <= 48


def test_a_short_gap_in_a_live_session_gives_full_assistance(tmp_path):
    """The runtime end to end: 40 samples lost at 2 kHz are one flagged tick, at full
    assistance, and the session goes on."""
    sc = scenario("paper-aan-s2", **{"emg.calibration_s": 0.5})
    with JitteredOutlet(2000.0, 7.0, late_s=0.0, drop=[(int(4.0 * 2000), 40)]) as out:
        p = prepare(sc, rig(), duration=3.5)
        s = Session(p, motors="sim", emg=f"lsl:{out.name}", log=tmp_path / "s.mcap", status=None)
        summary = s.run()
    assert summary.exit_status == 0 and s.emg.inlet.sample_clock.lost == 40
    log = read_log(tmp_path / "s.mcap")
    ticks = log["topics"]["/tick"]
    lam = np.array([r["lambda"] for r in ticks])
    assist = np.array([r["assist"] for r in ticks])
    gap = _one_gap_flag(log)
    assert (lam[gap] == 15).all() and (assist[gap] & _core.ASSIST_EMG_FAULT).all()


def _one_gap_flag(log) -> np.ndarray:
    """The ticks a session log flags with a GAP, checked to be one lost stretch: the tick the
    first sample after it came in, and the ticks right after that got no samples (the latest
    sample is still the flagged one; a loaded machine makes them)."""
    ticks = log["topics"]["/tick"]
    t = np.array([r["t"] for r in ticks])
    quality = np.array([r["emg_quality"] for r in ticks])
    with_samples = np.searchsorted(t, [m["t"] for m in log["topics"]["/emg"]])
    flagged = np.flatnonzero((quality & _core.EMG_GAP) != 0)
    assert len(flagged) >= 1 and (np.diff(flagged) == 1).all(), t[flagged]
    assert flagged[0] in with_samples and not np.isin(flagged[1:], with_samples).any()
    return flagged


def test_the_sample_clock_finds_lost_samples_beyond_the_jitter_and_none_in_clean_streams():
    """The clock alone, on stamps made here: two minutes of each kind of clean stream, and gaps
    of a few samples on top of them."""
    fs, n = 2000.0, 2000 * 120
    k = np.arange(n)
    rng = np.random.default_rng(3)

    def run(stamps, chunk=20):
        clock = SampleClock(fs)
        t = np.concatenate([clock(stamps[i : i + chunk]) for i in range(0, len(stamps), chunk)])
        return clock, np.flatnonzero(np.diff(t) > 1.5 / fs) + 1, t

    lost = np.ones(n, bool)
    for at, m in ((40, 3), (70, 5), (100, 40)):
        lost[int(at * fs) : int(at * fs) + m] = False
    # A sample clock (exact stamps), a driver stamping each 10 ms chunk at push time (late by
    # up to 4 ms), one stamping every sample at push time (all of a chunk at once), and
    # amplifier clocks 100 and 500 ppm off the nominal rate.
    kinds = {
        "exact": 50 + k / fs,
        "push": 50 + k / fs + np.repeat(rng.uniform(0, 0.004, n // 20), 20),
        "per-sample push": 50 + np.repeat(k[19::20], 20) / fs,
        "fast clock": 50 + k / fs * (1 - 100e-6) + np.repeat(rng.uniform(0, 0.002, n // 20), 20),
        "slow clock": 50 + k / fs * (1 + 500e-6) + np.repeat(rng.uniform(0, 0.002, n // 20), 20),
    }
    for kind, stamps in kinds.items():
        clock, gaps, t = run(stamps)
        assert len(gaps) == 0 and clock.lost == 0, kind
        # The session time follows the stamps (within the jitter), whatever the clock's rate.
        assert np.abs(t - stamps)[-1000:].max() < 0.011, kind
        clock, gaps, t = run(stamps[lost])
        expect = [3, 5, 40] if kind == "exact" else [40]
        assert clock.gaps == len(expect) == len(gaps), kind
        if kind == "exact":
            np.testing.assert_allclose(np.diff(t)[gaps - 1] * fs, np.array(expect) + 1, atol=1e-3)
            assert clock.lost == 48
    # While it measures the jitter (the first second), only a lateness over 20 ms is a gap.
    early = np.delete(50 + k[:4000] / fs, np.arange(1000, 1010))
    assert SampleClock(fs)(early).size == 3990 and run(early)[0].gaps == 0
    assert run(np.delete(50 + k[:4000] / fs, np.arange(1000, 1050)))[0].gaps == 1
