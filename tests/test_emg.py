"""The sEMG effort pipeline against scipy and direct computations, its rules on crafted signals,
the quality checks on crafted faults, the loaders on files written here, the synthetic subjects."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from aanexo import _core, emg
from aanexo.cli import main
from aanexo.emg import MuscleEffort, RecordingError

FS = 2000.0


def noise(n: int, seed: int = 0, amp: float = 0.1) -> np.ndarray:
    return amp * np.random.default_rng(seed).standard_normal(n)


def test_streaming_equals_batch_exactly():
    x = noise(60_000) + 0.7  # with a DC offset
    x[20_000:20_010] = np.nan
    est = MuscleEffort(FS)
    batch = est.process(x)
    rng = np.random.default_rng(3)
    cuts = np.sort(rng.choice(np.arange(1, len(x)), 40, replace=False))
    parts = [est.push_trace(chunk) for chunk in np.split(x, cuts)]
    for name in ("filtered", "rms", "beta", "alpha", "calibrating", "quality"):
        streamed = np.concatenate([getattr(p, name) for p in parts])
        np.testing.assert_allclose(streamed, getattr(batch, name), rtol=0, atol=1e-12)
    # One sample at a time too.
    est.reset()
    one = np.array([est.push(x[k : k + 1])[0] for k in range(5000)])
    np.testing.assert_allclose(one, batch.alpha[:5000], rtol=0, atol=1e-12)


@pytest.mark.parametrize("fs", [1000.0, 2000.0, 2148.1481])
def test_filter_equals_scipy(fs):
    x = noise(int(8 * fs), seed=1) + 1.5
    est = MuscleEffort(fs)
    ref_sos = sps.butter(5, [20, 150], "bandpass", fs=fs, output="sos")
    np.testing.assert_allclose(est.sos, ref_sos, rtol=0, atol=0)
    causal = est.process(x).filtered
    # The first level is removed: the filter starts in its steady state (no ringing from DC).
    np.testing.assert_allclose(causal, sps.sosfilt(ref_sos, x - x[0]), rtol=0, atol=1e-12)
    zero = est.process(x, zero_phase=True).filtered
    np.testing.assert_allclose(zero, sps.sosfiltfilt(ref_sos, x - x.mean()), rtol=0, atol=1e-12)


def test_rms_equals_direct_computation():
    x = noise(30_000, seed=2) * np.linspace(0.2, 3, 30_000)
    est = MuscleEffort(FS, window_s=0.2)
    tr = est.process(x)
    w = 400
    sq = tr.filtered**2
    direct = np.array([np.sqrt(sq[max(0, k - w + 1) : k + 1].mean()) for k in range(len(sq))])
    np.testing.assert_allclose(tr.rms, direct, rtol=1e-12, atol=1e-15)


def test_rms_does_not_drift_over_hours():
    """Two hours at 2 kHz: the running sum is refreshed, so the RMS stays exact."""
    est = MuscleEffort(FS)
    x = noise(int(FS * 60), seed=9, amp=1.0)
    for _ in range(120):  # 120 minutes, pushed a minute at a time
        tr = est.push_trace(x)
    sq = tr.filtered[-400:] ** 2
    assert tr.rms[-1] == pytest.approx(np.sqrt(sq.mean()), rel=1e-12)


def burst_signal():
    """Quiet, a burst of 1 in the calibration, quiet, a burst of 2 at 15 s, quiet."""
    n = int(30 * FS)
    amp = np.full(n, 0.1)
    amp[int(2 * FS) : int(3 * FS)] = 1.0
    amp[int(15 * FS) : int(16 * FS)] = 2.0
    return noise(n, seed=4, amp=1.0) * amp


def test_calibration_and_beta_raising_rules():
    x = burst_signal()
    tr = MuscleEffort(FS).process(x)
    assert tr.calibrating[: int(10 * FS)].all() and not tr.calibrating[int(10 * FS) :].any()
    assert np.all(np.diff(tr.beta) >= 0), "β never falls"
    clean = tr.quality == 0
    # β is the running maximum of the clean full-window RMS.
    full = np.arange(len(x)) >= 399
    running = np.maximum.accumulate(np.where(clean & full, tr.rms, 0.0))
    np.testing.assert_array_equal(tr.beta, running)
    b_cal = tr.beta[int(10 * FS)]
    assert b_cal == pytest.approx(tr.rms[int(2 * FS) : int(4 * FS)].max())
    assert tr.beta[-1] > 1.8 * b_cal, "raised by the larger burst after calibration"
    assert 0 <= tr.alpha.min() and tr.alpha.max() <= 1
    # The loud burst reads as full effort, the quiet stretch between bursts as low effort.
    assert tr.alpha[int(15.5 * FS)] > 0.9
    assert tr.alpha[int(12 * FS)] < 0.2


@pytest.mark.parametrize(
    ("fault", "bit"),
    [
        ("nan", emg.NONFINITE),
        ("inf", emg.NONFINITE),
        ("flat", emg.FLAT),
        ("clip", emg.CLIPPED),
        ("gap", emg.GAP),
    ],
)
def test_quality_flags_on_crafted_faults(fault, bit):
    n = int(20 * FS)
    x = noise(n, seed=5)
    t = np.arange(n) / FS
    a, b = int(14 * FS), int(14.5 * FS)
    rails = None
    if fault == "nan":
        x[a:b] = np.nan
    elif fault == "inf":
        x[a:b] = np.inf
    elif fault == "flat":
        x[a:b] = 0.0123
    elif fault == "clip":
        rails = (-1.0, 1.0)
        x[a:b] = 1.0  # at the rail: loud and clipped
        x[a:b:2] = -1.0
    elif fault == "gap":
        t[a:] += 0.25
        b = a + 1  # the fault is the one step
    tr = MuscleEffort(FS, rails=rails).process(x, t)
    hit = (tr.quality & bit) != 0
    first = a + (int(0.05 * FS) - 1 if fault == "flat" else 0)
    assert hit[first], "flagged where the fault is"
    assert not hit[: a - 1].any(), "not flagged before it"
    settle = int(0.25 * FS)
    assert not tr.usable[first : b + settle - 1].any(), "nothing usable during and just after it"
    assert tr.usable[b + settle + 10 :].all(), "usable again once settled"
    # The fault never raises β (a clipped burst is far louder than the signal); later, clean
    # noise may nudge it up a little, as any new maximum does.
    assert tr.beta[b + settle - 1] == tr.beta[a - 1]
    assert tr.beta[-1] < 1.2 * tr.beta[a - 1]
    assert np.isfinite(tr.alpha).all() and np.isfinite(tr.filtered).all()


@pytest.mark.parametrize(
    ("burst", "rails"),
    [("into the rail", (-1.0, 1.0)), ("into the rail", None), ("overdriven", None)],
)
def test_a_clipped_burst_leaves_beta_and_alpha_as_they_were(burst, rails):
    """A 1 s burst clipped at the rails, flagged, must not raise β (issue 15: β rose 1.8x 250 ms
    after such a burst, and α read 44 % low from then on). Into the rail: overdriven into the low
    rail (a motion artefact) on a signal with a DC level, whose band-pass rings after it for
    longer than the hold-off. Overdriven: 20x, clipped at ±1 with no rails stated, so the
    clipping is found only once a run sits at the extreme, after the burst's first windows."""
    n = int(40 * FS)
    a, b = int(20 * FS), int(21 * FS)
    if burst == "into the rail":
        x = 0.5 + noise(n, seed=11, amp=0.05)
        y = x.copy()
        y[a:b] = -1.5 + 20 * (x[a:b] - 0.5)
    else:
        x = noise(n, seed=0)
        y = x.copy()
        y[a:b] *= 20
    y = np.clip(y, -1.0, 1.0)
    est = MuscleEffort(FS, rails=rails)
    tr, ref = est.process(y), est.process(x)
    assert (tr.quality[a:b] != 0).mean() > 0.96
    before = tr.beta[a - 1]
    after = slice(b + int(2 * FS), None)
    assert tr.beta[after][0] == pytest.approx(before, rel=0.02), "β after the burst vs before it"
    # Later, clean noise raises β as it raises the clean recording's, no more.
    assert tr.beta[-1] == pytest.approx(ref.beta[-1], rel=0.02)
    assert np.median(tr.alpha[after] / ref.alpha[after]) > 0.98, "α after the burst is not low"
    # From the first clipped sample on, β is the one before the burst, until the filter's
    # settling and one window after the last.
    clipped = a + np.flatnonzero(tr.quality[a:b] & emg.CLIPPED)
    freeze = round(est.beta_freeze_s * FS)
    assert 0.35 < est.beta_freeze_s < 0.5
    assert (tr.beta[clipped[0] : clipped[-1] + freeze] == before).all()


def test_multichannel_matches_single_and_combines_safely():
    x = np.column_stack([noise(30_000, 6), noise(30_000, 7, amp=0.3)])
    x[25_000:25_100, 1] = np.nan
    est = MuscleEffort(FS)
    tr = est.process(x)
    assert tr.alpha.shape == (30_000, 2) and tr.channels == 2
    for k in range(2):
        np.testing.assert_array_equal(tr.alpha[:, k], est.process(x[:, k]).alpha)
    alpha, quality = tr.combined()
    np.testing.assert_allclose(alpha, tr.alpha.mean(axis=1))
    assert (quality[25_000:25_100] & emg.NONFINITE).all()
    with pytest.raises(ValueError, match="the stream has 2 channels, got 1"):
        est.push(x[:10]) is not None and est.push(x[:10, 0])


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"band: need 0 < low < high < fs/2 = 100 Hz"):
        MuscleEffort(200.0)
    with pytest.raises(ValueError, match="fs: must be a positive rate"):
        MuscleEffort(-1)
    with pytest.raises(ValueError, match="rails: need low < high"):
        MuscleEffort(FS, rails=(1.0, -1.0))
    with pytest.raises(ValueError, match=r"timestamps: expected shape \(10,\)"):
        MuscleEffort(FS).process(np.zeros(10), np.zeros(9))
    with pytest.raises(ValueError, match="signal: expected shape"):
        MuscleEffort(FS).process(np.zeros((2, 2, 2)))


def test_the_rust_pipeline_takes_its_settings_by_name():
    """``_core.EffortPipeline`` takes the rate and then EffortConfig's fields by keyword, the
    band-pass as a ``(sections, 6)`` array: the same pipeline as ``MuscleEffort``'s."""
    est = MuscleEffort(FS)
    x = noise(4000, 3)
    settings = {
        "sos": est.sos,
        "window": 400,
        "calibration": 20_000,
        "rails": None,
        "flat_samples": 100,
        "flat_tol": 0.0,
        "gap_factor": 1.5,
        "holdoff": 500,
    }
    ours = _core.EffortPipeline(FS, **settings).push(x)
    for a, b in zip(ours, est.pipeline().push(x), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(TypeError):
        _core.EffortPipeline(FS, est.sos, 400, 20_000, None, 100, 0.0, 1.5, 500)
    with pytest.raises(ValueError, match=r"sos: expected shape \(sections, 6\)"):
        _core.EffortPipeline(FS, **{**settings, "sos": est.sos[:, :5].copy()})


# --- loaders -------------------------------------------------------------------------------


def test_csv_with_time_column(tmp_path):
    x = noise(4000)
    p = tmp_path / "rec.csv"
    t = np.arange(4000) / FS
    p.write_text(
        "time,biceps [mV],triceps [mV]\n"
        + "\n".join(
            f"{a},{b},{c}" for a, b, c in zip(t.tolist(), x.tolist(), (-x).tolist(), strict=True)
        )
    )
    rec = emg.load(p)
    assert rec.fs == pytest.approx(FS) and rec.channels == ["biceps [mV]", "triceps [mV]"]
    assert rec.units == ["mV", "mV"]
    np.testing.assert_array_equal(rec.signal("biceps"), x)
    assert emg.load(p, channel="tri").channels == ["triceps [mV]"]
    with pytest.raises(RecordingError, match="the file's rate is 2000 Hz but fs = 1000 Hz"):
        emg.load(p, fs=1000)
    with pytest.raises(RecordingError, match="'deltoid' is not a channel"):
        emg.load(p, channel="deltoid")


def test_csv_without_time_needs_fs(tmp_path):
    p = tmp_path / "raw.csv"
    p.write_text("EMG1\n" + "\n".join(str(v) for v in noise(100).tolist()))
    with pytest.raises(RecordingError, match="no time column; give the sampling rate"):
        emg.load(p)
    assert emg.load(p, fs=1500).fs == 1500
    bad = tmp_path / "bad.csv"
    bad.write_text("time,EMG\n0,1\n0.0005,2\n0.0010,x\n")
    with pytest.raises(RecordingError, match="row 4, column 'EMG': 'x' is not a number"):
        emg.load(bad)
    jitter = tmp_path / "jitter.csv"
    jitter.write_text("time,EMG\n" + "\n".join(f"{v},{k}" for k, v in enumerate([0, 1, 2, 4, 5])))
    with pytest.raises(RecordingError, match="inconsistent rate in column 'time'"):
        emg.load(jitter)


def test_delsys_trigno_export(tmp_path):
    """EMGworks-style: metadata lines, then interleaved X[s] columns per sensor, an accelerometer
    at another rate whose column ends early."""
    n, fs = 2000, 1925.925
    t = np.arange(n) / fs
    x1, x2 = noise(n, 1), noise(n, 2)
    lines = ["Application: EMGworks Analysis", "Date/Time: 12/14/2026 09:00:00", ""]
    lines.append(
        "X[s],Trigno sensor 1: EMG 1 [V],X[s],Trigno sensor 2: EMG 2 [V],X[s],"
        "Trigno sensor 1: ACC X [g]"
    )
    for k in range(n):
        acc = f"{k / 148.148:.6f},{0.01 * k:.4f}" if k < 150 else ","
        lines.append(f"{t[k]:.6f},{float(x1[k])},{t[k]:.6f},{float(x2[k])},{acc}")
    p = tmp_path / "trigno.csv"
    p.write_text("\n".join(lines) + "\n")
    rec = emg.load(p)
    assert rec.fs == pytest.approx(fs, rel=1e-4)
    assert rec.channels == ["Trigno sensor 1: EMG 1 [V]", "Trigno sensor 2: EMG 2 [V]"]
    assert rec.units == ["V", "V"] and any("ACC X" in note for note in rec.notes)
    np.testing.assert_allclose(rec.signal("EMG 2"), x2)


def test_edf_and_bdf(tmp_path):
    import pyedflib

    for ext, ftype in (("edf", pyedflib.FILETYPE_EDFPLUS), ("bdf", pyedflib.FILETYPE_BDFPLUS)):
        p = tmp_path / f"rec.{ext}"
        x = np.column_stack([noise(4000, 1), noise(4000, 2)])
        w = pyedflib.EdfWriter(str(p), 2, file_type=ftype)
        w.setSignalHeaders(
            [
                {
                    "label": name,
                    "dimension": "mV",
                    "sample_frequency": 2000,
                    "physical_max": 1.0,
                    "physical_min": -1.0,
                    "digital_max": 8388607 if ext == "bdf" else 32767,
                    "digital_min": -8388608 if ext == "bdf" else -32768,
                }
                for name in ("biceps", "triceps")
            ]
        )
        w.writeSamples([x[:, 0].copy(), x[:, 1].copy()])
        w.close()
        rec = emg.load(p, channel="biceps")
        assert rec.fs == 2000 and rec.units == ["mV"] and rec.n_samples == 4000
        resolution = 2.0 / (2**24 if ext == "bdf" else 2**16)
        np.testing.assert_allclose(rec.signal(), x[:, 0], atol=resolution)
        assert rec.rails_of() == (-1.0, 1.0)  # the physical range: the clipping check's rails
    fake = tmp_path / "fake.edf"
    fake.write_text("time,EMG\n0,1\n")
    with pytest.raises(RecordingError, match="fake.edf: not an EDF or BDF file"):
        emg.load(fake)


def test_c3d_analogs(tmp_path):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("marker",)
    c["data"]["points"] = np.zeros((4, 1, 50))
    c["parameters"]["ANALOG"]["RATE"]["value"] = [2000]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = ("EMG_biceps", "EMG_triceps")
    x = np.stack([noise(1000, 1), noise(1000, 2)])
    c["data"]["analogs"] = x[None, :, :]
    p = tmp_path / "trial.c3d"
    c.write(str(p))
    rec = emg.load(p, channel="biceps")
    assert rec.fs == 2000 and rec.n_samples == 1000
    np.testing.assert_allclose(rec.signal(), x[0], rtol=1e-6, atol=1e-7)
    assert rec.rails is None  # no ANALOG:BITS: no stated range
    # With the converter's bits stated, its range in volts is the rails: (raw - offset) * scale.
    c.add_parameter("ANALOG", "BITS", [16])
    c["parameters"]["ANALOG"]["SCALE"]["value"] = [1e-4, 2e-4]
    c.write(str(p))
    scale = ezc3d.c3d(str(p))["parameters"]["ANALOG"]["SCALE"]["value"]  # as stored (float32)
    lo, hi = emg.load(p).rails_of("triceps")
    assert lo == pytest.approx(-32768 * scale[1], rel=1e-12) and lo == pytest.approx(-6.5536)
    assert hi == pytest.approx(32767 * scale[1], rel=1e-12)
    fake = tmp_path / "fake.c3d"
    fake.write_bytes(b"not a c3d file at all")
    with pytest.raises(RecordingError, match="fake.c3d: not a C3D file"):
        emg.load(fake)


def test_loader_errors(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        emg.load(tmp_path / "none.csv")
    (tmp_path / "rec.wav").write_bytes(b"RIFF")
    with pytest.raises(RecordingError, match="unknown recording type '.wav'"):
        emg.load(tmp_path / "rec.wav")


# --- synthetic subjects ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def subject_efforts():
    out = {}
    for s in (1, 2, 3, 4):
        rec = emg.synthetic(s, 90.0, seed=0)
        tr = MuscleEffort(rec.fs).process(rec.signal())
        out[s] = tr.alpha[tr.usable]
    return out


def test_synthetic_profiles_have_the_papers_effort_levels(subject_efforts):
    med = {s: float(np.median(a)) for s, a in subject_efforts.items()}
    p95 = {s: float(np.percentile(a, 99.5)) for s, a in subject_efforts.items()}
    # Subject 1: low to medium (the FIS's Low set ends at 40 %, Medium starts at 20 %).
    assert 0.15 < med[1] < 0.35 and p95[1] < 0.5
    # Subject 2: medium, with high peaks.
    assert 0.35 < med[2] < 0.6 and p95[2] > 0.8
    # Subjects 3 and 4: medium to high.
    assert med[3] > 0.55 and med[4] > 0.55
    assert med[1] < med[2] < min(med[3], med[4])


def test_synthetic_is_deterministic_and_tied_to_the_trajectory():
    from aanexo.trajectory import Trajectory

    a = emg.synthetic(3, 20.0, seed=7)
    b = emg.synthetic(3, 20.0, seed=7)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert not np.array_equal(a.samples, emg.synthetic(3, 20.0, seed=8).samples)
    assert a.fs == 2000 and a.units == ["mV"] and a.n_samples == 40_000
    # A trajectory that never moves: no flexion phases, activation at the rest level.
    still = Trajectory([[0.0, 0.0], [0.0, 0.0]], 1.0, 1.0)
    rec = emg.synthetic(1, 30.0, trajectory=still)
    tr = MuscleEffort(rec.fs).process(rec.signal())
    assert np.median(tr.alpha[tr.usable]) < 0.2
    with pytest.raises(ValueError, match="subject: expected one of"):
        emg.synthetic(5, 10.0)


# --- CLI -------------------------------------------------------------------------------------


def test_cli_emg_effort(tmp_path, capsys):
    out, png = tmp_path / "e.csv", tmp_path / "e.png"
    assert (
        main(
            ["emg", "effort", "synthetic:1", "--duration", "20", "-o", str(out), "--plot", str(png)]
        )
        == 0
    )
    header = out.read_text().splitlines()[0]
    assert header == "t,raw,filtered,rms,beta,alpha,calibrating,quality"
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "mean effort" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["synthetic:9"], "subject: expected one of [1, 2, 3, 4]"),
        (["synthetic:x"], "expected synthetic:N"),
        (["none.csv"], "none.csv: no such file"),
        (["synthetic:1", "--band", "20", "1500"], "band: need 0 < low < high < fs/2"),
    ],
)
def test_cli_emg_errors(args, fragment, tmp_path, monkeypatch):
    import subprocess
    import sys

    monkeypatch.chdir(tmp_path)
    r = subprocess.run(
        [sys.executable, "-m", "aanexo", "emg", "effort", *args, "-o", "o.csv"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0]


def test_an_overdriven_burst_is_flagged_without_rails_and_leaves_beta():
    """An amplifier saturating at rails nobody stated: the runs pinned at the extreme value are
    flagged, and the burst does not raise the adaptive maximum."""
    fs = 2000
    rng = np.random.default_rng(1)
    x = rng.standard_normal(16 * fs)
    burst = slice(12 * fs, int(12.5 * fs))
    x[burst] *= 20
    x = np.clip(x, -8, 8)  # the rails: beyond every sample before the burst
    tr = MuscleEffort(fs).process(x)
    before = tr.beta[12 * fs - 1]
    assert abs(tr.beta[-1] / before - 1) < 0.01
    # The third sample in a row at the same extreme, and every one after it, is clipped.
    third = (x[2:] == x[1:-1]) & (x[1:-1] == x[:-2]) & (np.abs(x[2:]) == 8)
    clipped = (tr.quality[2:] & _core.EMG_CLIPPED) != 0
    assert third.sum() > 50 and np.array_equal(clipped[third], np.ones(third.sum(), bool))
    qb = tr.quality[burst]
    first = int(np.flatnonzero(qb)[0])
    assert first < 20 and (qb[first:] != 0).all()  # from the first run on, the whole burst
    assert not (tr.quality[2 * fs : 12 * fs] & _core.EMG_CLIPPED).any()


def _xdf_chunk(tag: int, body: bytes) -> bytes:
    import struct

    n = len(body) + 2
    return b"\x08" + struct.pack("<Q", n) + struct.pack("<H", tag) + body


def write_xdf(path, streams) -> None:
    """A minimal XDF file (the format's specification, as LabRecorder writes it): a file header,
    then per stream a header, one samples chunk with a time stamp on every sample, a footer.
    ``streams``: (id, name, type, fs, labels, samples (n, ch), stamps)."""
    import struct

    out = [b"XDF:", _xdf_chunk(1, b'<?xml version="1.0"?><info><version>1.0</version></info>')]
    for sid, name, stype, fs, labels, x, stamps, *rails in streams:
        ranges = rails[0] if rails else [None] * len(labels)
        rng_xml = "<physical_min>{}</physical_min><physical_max>{}</physical_max>"
        chans = "".join(
            f"<channel><label>{lb}</label><unit>mV</unit>"
            + (rng_xml.format(*r) if r else "")
            + "</channel>"
            for lb, r in zip(labels, ranges, strict=True)
        )
        head = (
            f'<?xml version="1.0"?><info><name>{name}</name><type>{stype}</type>'
            f"<channel_count>{x.shape[1]}</channel_count><nominal_srate>{fs}</nominal_srate>"
            f"<channel_format>double64</channel_format><source_id>{name}</source_id>"
            f"<desc><channels>{chans}</channels></desc></info>"
        )
        out.append(_xdf_chunk(2, struct.pack("<I", sid) + head.encode()))
        body = struct.pack("<I", sid) + b"\x04" + struct.pack("<I", len(x))
        for row, ts in zip(x, stamps, strict=True):
            body += b"\x08" + struct.pack("<d", ts) + struct.pack(f"<{x.shape[1]}d", *row)
        out.append(_xdf_chunk(3, body))
        foot = (
            f'<?xml version="1.0"?><info><first_timestamp>{stamps[0]}</first_timestamp>'
            f"<last_timestamp>{stamps[-1]}</last_timestamp><sample_count>{len(x)}"
            "</sample_count></info>"
        )
        out.append(_xdf_chunk(6, struct.pack("<I", sid) + foot.encode()))
    path.write_bytes(b"".join(out))


def test_xdf_from_labrecorder_loads_the_emg_stream(tmp_path):
    rng = np.random.default_rng(3)
    emg_x = rng.standard_normal((3000, 2))
    stamps = 100.0 + np.arange(3000) / 2000.0
    markers = rng.standard_normal((40, 1))
    path = tmp_path / "session.xdf"
    write_xdf(
        path,
        [
            (1, "Trigno", "EMG", 2000.0, ["Biceps", "Triceps"], emg_x, stamps),
            (2, "Mocap", "MoCap", 100.0, ["x"], markers, 100.0 + np.arange(40) / 100.0),
        ],
    )
    rec = emg.load(path)
    assert rec.fs == 2000.0 and rec.channels == ["Biceps", "Triceps"] and rec.units == ["mV"] * 2
    assert np.array_equal(rec.samples, emg_x)
    assert np.allclose(rec.t, stamps - 100.0, atol=1e-9)
    assert np.array_equal(emg.load(path, channel="Triceps").samples[:, 0], emg_x[:, 1])
    assert emg.load(path, stream="Mocap").fs == 100.0
    with pytest.raises(RecordingError, match=r"no 'EEG' \(streams: Trigno \(type EMG\), Mocap"):
        emg.load(path, stream="EEG")
    assert rec.rails is None
    # A channel's physical_min / physical_max in the stream's metadata are its rails.
    write_xdf(path, [(1, "T", "EMG", 2000.0, ["B", "T"], emg_x, stamps, [(-5, 5), None])])
    assert emg.load(path).rails == [(-5.0, 5.0), None]


def test_a_maximum_that_is_mostly_noise_is_no_reference():
    """With the electrode's noise floor stated, a β no larger than three times it (an electrode
    that picks up only noise) gives no effort to trust: NO_REFERENCE, full assistance."""
    fs = 2000
    x = np.random.default_rng(5).standard_normal(4 * fs)
    quiet = MuscleEffort(fs, noise_floor=0.5).process(x)  # β ≈ 0.6: within 3x the floor
    assert (quiet.quality[fs:] & _core.EMG_NO_REFERENCE).all() and (quiet.alpha[fs:] == 0).all()
    loud = MuscleEffort(fs, noise_floor=0.1).process(x)
    assert not (loud.quality[fs:] & _core.EMG_NO_REFERENCE).any()
    assert np.array_equal(loud.alpha, MuscleEffort(fs).process(x).alpha)
    with pytest.raises(ValueError, match="noise_floor"):
        MuscleEffort(fs, noise_floor=-1)
