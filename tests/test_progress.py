"""``aanexo subject report``: is the patient getting better?

Two virtual subjects, each six weekly sessions of the bundled ``virtual-subject`` scenario
through the runtime on simulated motors in lock-step, logged by the runtime's own writer: V01
gets stronger (the person's elbow torque ``human.gain`` rises 0.2 → 1.45 N·m at full effort),
V02 does not (0.8 N·m every session, a new sEMG seed each). The report must find V01's
improvement — less of the work done by the robot, more torque from the person, beyond the
session-to-session noise — and none in V02; refuse a session of another subject, naming it;
and write tables that hold what the logs say.
"""

from __future__ import annotations

import csv
import math
import re
import shutil
from datetime import UTC, datetime

import numpy as np
import pyarrow.parquet as pq
import pytest

from aanexo.cli import main
from aanexo.progress import metrics, virtual
from aanexo.progress.report import report
from aanexo.progress.series import FUGL_MEYER_CAVEAT
from aanexo.progress.trend import PAIR_THRESHOLD, trend
from aanexo.runtime.errors import SessionError
from aanexo.runtime.log import SessionLog
from aanexo.runtime.review import load, metadata, to_result

SHARE, PERSON = "robot_work_share_pct_j4", "person_torque_mean_nm_j4"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("subjects")
    improving = virtual.subject(d / "V01", "V01", virtual.IMPROVING_GAINS, seed=0)
    flat = virtual.subject(d / "V02", "V02", [0.8] * 6, seed=100)
    return {"V01": improving, "V02": flat, "dir": d}


@pytest.fixture(scope="module")
def improving(logs, tmp_path_factory):
    return report([logs["dir"] / "V01"], tmp_path_factory.mktemp("report_V01"))


@pytest.fixture(scope="module")
def flat(logs, tmp_path_factory):
    return report([logs["dir"] / "V02"], tmp_path_factory.mktemp("report_V02"))


# --- what the report finds ---------------------------------------------------------------------


def test_the_improvement_put_in_is_found(improving):
    share, person = improving.trends[SHARE], improving.trends[PERSON]
    # Less of the work done by the robot, week by week, beyond the noise...
    assert share.trend_beyond_noise and share.slope_ci[1] < 0
    assert share.change_since_first < -25.0  # percentage points
    assert abs(share.change_since_first) > PAIR_THRESHOLD * share.noise
    # ... and more torque from the person.
    assert person.trend_beyond_noise and person.slope_ci[0] > 0
    assert person.latest > 1.8 * person.first
    assert abs(person.change_since_first) > PAIR_THRESHOLD * person.noise
    text = improving.markdown.read_text()
    assert re.search(
        r"trend beyond the session-to-session noise in [^\n]*the robot's share of "
        r"the work, elbow \(joint 4\)",
        text,
    )
    assert re.search(
        r"The robot's share of the work, elbow \(joint 4\): 6\d\.\d % → 2\d\.\d % "
        r"\(-3\d\.\d points; \d+\.\d× the session-to-session noise, beyond it\)",
        text,
    )
    assert re.search(
        r"The person's own torque, mean, elbow \(joint 4\): 0\.\d\d N·m → 0\.\d\d "
        r"N·m \(\+0\.\d\d N·m; \d+\.\d× the session-to-session noise, beyond it\)",
        text,
    )


def test_no_improvement_is_found_in_a_subject_who_did_not_improve(flat):
    for key in (SHARE, PERSON):
        t = flat.trends[key]
        assert t.trend_beyond_noise is False, key
        assert t.slope_ci[0] < 0 < t.slope_ci[1], key
        assert not t.first_beyond_noise and not t.previous_beyond_noise, key
    text = flat.markdown.read_text()
    assert "no trend beyond the session-to-session noise in any metric" in text
    assert text.count("no change beyond the noise") == 2  # the share and the person's torque


def test_the_noise_is_the_sessions_scatter_not_the_trend(improving, flat):
    # V02's sessions scatter by a few points of work share; V01's about its trend no more
    # than that (its trend is not noise).
    assert 0.5 < flat.trends[SHARE].noise < 5.0
    assert improving.trends[SHARE].noise < 2.0 * flat.trends[SHARE].noise


def test_the_report_says_what_it_is_not(improving):
    md, html = improving.markdown.read_text(), improving.html.read_text()
    for text in (md, html):
        assert "not a clinical score" in text and "Fugl-Meyer" in text
    assert FUGL_MEYER_CAVEAT in md
    assert "about one in twenty trends" in md


# --- the tables --------------------------------------------------------------------------------


def test_the_tables_hold_one_row_a_session_by_name(improving, logs):
    out = improving.out
    with open(out / "sessions.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    table = pq.read_table(out / "sessions.parquet")
    cols = table.to_pydict()
    assert len(rows) == table.num_rows == 6
    assert [r["session"] for r in rows] == [p.name for p in logs["V01"]]
    assert cols["subject_id"] == ["V01"] * 6
    assert [float(r["days"]) for r in rows] == [0.0, 7.0, 14.0, 21.0, 28.0, 35.0]
    assert cols["date"][0] == "2025-01-06" and cols["date"][-1] == "2025-02-10"
    for k in (0, 5):  # the first and the last, against their logs
        r, rec = rows[k], load(logs["V01"][k])
        run = rec.ticks["state"] <= 1
        # The robot's share is the session report's number for the same log.
        share = 100 * to_result(rec).metrics["exo_work_share"][3]
        assert float(r[SHARE]) == pytest.approx(share, rel=1e-12)
        assert cols[SHARE][k] == pytest.approx(share, rel=1e-12)
        # The person's torque: the observer's column, read by name, over the tracking.
        person = float(np.mean(np.abs(rec.ticks["tau_ext4"][run])))
        assert float(r[PERSON]) == pytest.approx(person, rel=1e-9)
        assert float(r["rom_reference_deg_j4"]) == pytest.approx(120.0, abs=0.01)
        assert r["stop"] == "end of the trajectory" and r["ended_early"] == "0"
    assert cols[SHARE][0] > cols[SHARE][-1] + 25 and cols[PERSON][-1] > cols[PERSON][0]
    # Each Parquet column says what it is.
    field = table.schema.field(SHARE)
    assert b"robot's share" in field.metadata[b"description"] and field.metadata[b"unit"] == b"%"


def test_the_movements_table_holds_every_stroke(improving):
    t = pq.read_table(improving.out / "movements.parquet").to_pydict()
    assert len(t["session"]) == 6 * 6  # six sessions of three flexions and three extensions
    assert set(t["joint"]) == {4}
    for k in range(0, 36, 6):
        assert t["direction"][k : k + 6] == [1, -1, 1, -1, 1, -1]
    assert all(115 < a < 125 for a in t["amplitude_deg"])
    assert all(-4.0 < s < -1.4 for s in t["sparc"])  # a speed profile less smooth than one bump
    with open(improving.out / "movements.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 36


def test_the_html_is_self_contained(improving):
    html = improving.html.read_text()
    assert len(improving.figures) == 4
    assert html.count('src="data:image/png;base64,') == len(improving.figures)
    assert re.findall(r'(?:src|href)="(?!data:)', html) == []  # nothing fetched from elsewhere
    assert "http://" not in html and "https://" not in html
    md = improving.markdown.read_text()
    for p in improving.figures:
        assert p.stat().st_size > 20_000 and f"figures/{p.name}" in md


# --- refusals and bad input --------------------------------------------------------------------


def test_a_foreign_subjects_session_is_refused_naming_it(logs, tmp_path, capsys):
    out = tmp_path / "out"
    assert (
        main(
            [
                "subject",
                "report",
                str(logs["dir"] / "V01"),
                str(logs["V02"][2]),
                "--out",
                str(out),
                "-q",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0] == (
        "aanexo: error: V02-s03.mcap: subject V02, not V01 (the subject of the other 6 "
        "sessions): a report is of one subject's sessions"
    )
    assert not out.exists()  # refused before anything was read or written
    # Whose sessions to expect can be said; then V01's are the foreign ones.
    assert (
        main(
            [
                "subject",
                "report",
                str(logs["V02"][0]),
                str(logs["V01"][0]),
                str(logs["V01"][1]),
                "--subject",
                "V02",
                "--out",
                str(out),
                "-q",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "V01-s01.mcap, V01-s02.mcap: subject V01, not V02" in err


def _bare_log(path, meta):
    log = SessionLog(path, ["t", "state"], meta, {})
    log.close()
    return path


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda d: d / "nowhere.mcap", "nowhere.mcap: no such file or folder"),
        (lambda d: (d / "empty").mkdir() or d / "empty", "empty: no .mcap session logs"),
        (
            lambda d: (
                (d / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)))
                and d / "junk.mcap"
            ),
            "junk.mcap: not a readable MCAP session log",
        ),
        (
            lambda d: _bare_log(d / "nobody.mcap", {"subject": "none", "started": "2025-01-06"}),
            "nobody.mcap: no subject id in the log (recorded without --subject SUBJECT.toml)",
        ),
        (
            lambda d: _bare_log(d / "undated.mcap", {"subject_id": "V01"}),
            "undated.mcap: the log has no start time (metadata 'started')",
        ),
        (
            lambda d: _bare_log(d / "baddate.mcap", {"subject_id": "V01", "started": "Monday"}),
            "baddate.mcap: metadata 'started': expected a date and time",
        ),
        (
            lambda d: _bare_log(d / "noticks.mcap", {"subject_id": "V01", "started": "2025-01-06"}),
            "noticks.mcap: not an aanexo session log (no /tick messages or scenario)",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(make, expected, tmp_path, capsys):
    target = make(tmp_path)
    assert main(["subject", "report", str(target), "--out", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aanexo: error: ") and expected in err[0], err
    assert "Traceback" not in err[0]


def test_no_sessions_at_all_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["subject", "report", "--out", "x"])
    assert e.value.code == 2
    assert "the following arguments are required: SESSION" in capsys.readouterr().err


def test_metadata_is_read_without_the_ticks(logs, tmp_path):
    meta = metadata(logs["V01"][0])
    assert meta["subject_id"] == "V01" and meta["started"] == "2025-01-06T09:00:00+0000"
    with pytest.raises(SessionError, match="no such session log"):
        metadata(tmp_path / "missing.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(SessionError, match="not a readable MCAP session log"):
        metadata(tmp_path / "empty.mcap")


# --- the command -------------------------------------------------------------------------------


def test_two_sessions_one_cut_short_and_progress_lines(logs, tmp_path, capsys):
    """Two sessions have no noise to compare against, and the report says so; a log whose
    writer was killed is read to its last chunk, with a note; the command says what it read."""
    d = tmp_path / "two"
    d.mkdir()
    shutil.copy(logs["V01"][0], d / "a.mcap")
    data = logs["V01"][5].read_bytes()
    (d / "b.mcap").write_bytes(data[: len(data) * 2 // 3])  # killed two thirds through
    assert main(["subject", "report", str(d), "--out", str(tmp_path / "out")]) == 0
    cap = capsys.readouterr()
    assert "subject V01: 2 session logs" in cap.err
    assert re.search(r"\[1/2\] a\.mcap: 2025-01-06 09:00, 0\.9 min, 6 movements", cap.err)
    assert "[2/2] b.mcap: 2025-02-10 09:00" in cap.err
    assert "wrote " in cap.out and "report.html" in cap.out
    md = (tmp_path / "out" / "report.md").read_text()
    assert "only two sessions (2025-01-06 and 2025-02-10)" in md
    assert "no noise estimate (fewer than 3 sessions)" in md
    assert "`b.mcap`: the log was cut short" in md
    assert "`b.mcap` (cut short)" in md
    # Quiet: nothing on stderr.
    assert main(["subject", "report", str(d), "--out", str(tmp_path / "q"), "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_a_session_that_stopped_early_says_why(logs, tmp_path):
    d = tmp_path / "s"
    d.mkdir()
    shutil.copy(logs["V01"][0], d / "V01-s01.mcap")
    virtual.session(
        d / "V01-s02.mcap",
        "V01",
        datetime(2025, 1, 8, 9, 0, tzinfo=UTC),
        0.3,
        seed=3,
        faults=["silent:4@20"],
    )
    w = report([d], tmp_path / "out")
    last = w.sessions[-1].row
    assert last["ended_early"] == 1 and last["stop_category"] == 0
    assert last["stop"] == "motor 4 silent (lost feedback)"
    assert last["stop_t_s"] == pytest.approx(20.0, abs=0.1)
    assert w.sessions[0].row["ended_early"] == 0
    md = w.markdown.read_text()
    assert (
        "1 of 2 sessions stopped before the end of their exercise: 2025-01-08: motor 4 "
        "silent (lost feedback) at 20.0 s." in md
    )
    assert "motor 4 silent (lost feedback) — before the end" in md


def test_virtual_sessions_are_real_session_logs(logs, tmp_path):
    """What `aanexo subject simulate` writes, `aanexo session report` reads."""
    assert main(["session", "report", str(logs["V02"][0]), "--out", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "| 4 |" in text and "end of the trajectory" in text


def test_subject_simulate_writes_dated_sessions(tmp_path, capsys):
    assert (
        main(
            [
                "subject",
                "simulate",
                str(tmp_path / "s"),
                "--id",
                "P7",
                "--gains",
                "0.5,0.5",
                "--start",
                "2025-03-03",
                "--every",
                "3.5",
                "--set",
                "scenario.duration=12",
                "-q",
            ]
        )
        == 0
    )
    paths = sorted((tmp_path / "s").glob("*.mcap"))
    assert [p.name for p in paths] == ["P7-s01.mcap", "P7-s02.mcap"]
    metas = [metadata(p) for p in paths]
    assert [m["started"] for m in metas] == ["2025-03-03T00:00:00+0000", "2025-03-06T12:00:00+0000"]
    assert metas[1]["virtual"] == "lock-step; human.gain = 0.5; emg.seed = 1"
    tk = load(paths[0]).ticks
    assert tk["t"][np.flatnonzero(tk["state"] >= 2)[0]] == pytest.approx(12.0)
    # A log is never overwritten.
    assert (
        main(
            [
                "subject",
                "simulate",
                str(tmp_path / "s"),
                "--id",
                "P7",
                "--gains",
                "1",
                "--set",
                "scenario.duration=5",
                "-q",
            ]
        )
        == 2
    )
    assert "a session log of that name exists" in capsys.readouterr().err
    assert main(["subject", "simulate", str(tmp_path / "t"), "--gains", "a,b"]) == 2
    assert "--gains: expected numbers separated by commas" in capsys.readouterr().err


# --- the pieces --------------------------------------------------------------------------------


def test_movements_are_the_references_strokes_from_rest_to_rest():
    fs = 100.0
    t = np.arange(0.0, 6.0, 1.0 / fs)
    # Up by 60° in 0..2 s, down in 2..4 s, then a 2° twitch: two movements, not three.
    q_d = np.where(t < 2, 30 * (1 - np.cos(np.pi * t / 2)), 0.0)
    q_d = np.where((t >= 2) & (t < 4), 30 * (1 + np.cos(np.pi * (t - 2) / 2)), q_d)
    q_d = np.where(t >= 4, 1 - np.cos(np.pi * (t - 4)), q_d)
    q_d = np.deg2rad(q_d)
    qd_d = np.gradient(q_d, t)
    qd = np.concatenate([np.zeros(5), qd_d[:-5]])  # the arm follows 50 ms late
    segs = metrics.movements(qd_d, q_d, qd, fs)
    assert len(segs) == 2
    up, down = segs
    # From where the arm's velocity took each sign to where it left it: 50 ms late.
    assert (up.start, up.stop, down.start) == (5, 205, 205) and down.stop in (405, 406)
    assert np.all(qd[up] >= 0) and np.all(qd[down] <= 0)


def test_trend_noise_and_confidence():
    days = np.arange(6) * 7.0
    wiggle = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    t = trend(days, 50.0 - days + wiggle)  # −7 a week, ±1 about it
    assert t.slope == pytest.approx(-7.0, abs=0.3) and t.trend_beyond_noise
    resid = wiggle - np.polyval(np.polyfit(days, wiggle, 1), days)
    assert t.noise == pytest.approx(math.sqrt(np.sum(resid**2) / 4))
    # −37 since the first, −9 since the previous, both beyond 2.8 σ ≈ 3.3.
    assert t.first_beyond_noise and t.previous_beyond_noise
    flat = trend(days, 50.0 + wiggle)
    assert not flat.trend_beyond_noise and flat.slope_ci[0] < 0 < flat.slope_ci[1]
    assert not flat.first_beyond_noise and not flat.previous_beyond_noise  # −2, −2
    same = trend(days, np.full(6, 3.0))
    assert same.noise == 0.0 and same.trend_beyond_noise is False
    two = trend([0, 7], [1.0, 2.0])
    assert two.noise is None and two.change_since_first == 1.0 and two.in_noise(1.0) is None
    assert trend([0], [1.0]) is None
    one_day = trend([0, 0, 0], [1.0, 2.0, 3.1])
    assert one_day.per == "session" and one_day.slope == pytest.approx(1.05)
    assert trend(days, [np.nan, 1, 2, np.nan, 4, 5]).n == 4  # a session without a value


def test_started_reads_what_aanexo_run_writes():
    want = datetime(2025, 1, 6, 9, 0, tzinfo=UTC)
    assert metrics.parse_started("2025-01-06T09:00:00+0000", "x") == want
    assert metrics.parse_started("2025-01-06T10:00:00+01:00", "x") == want
    assert metrics.parse_started("2025-01-06", "x").date() == want.date()


# --- a virtual patient ([person]) ------------------------------------------------------------


@pytest.fixture(scope="module")
def patients(tmp_path_factory):
    d = tmp_path_factory.mktemp("patients")
    level = "person.capability"
    virtual.subject(d / "P01", "P01", virtual.IMPROVING_CAPABILITIES, seed=0, level=level)
    virtual.subject(d / "P02", "P02", [0.3] * 6, seed=100, level=level)
    return {k: report([d / k], tmp_path_factory.mktemp(f"report_{k}")) for k in ("P01", "P02")}


def test_a_virtual_patient_who_grows_stronger_needs_less_help_and_one_who_does_not_the_same(
    patients,
):
    # P01's capability rises 0.15 → 0.65 (of 6 N·m at the elbow, their forearm on the robot):
    # the robot's share of the work falls and the person's own torque (the observer's, on a
    # model that knows their arm) rises, beyond the session-to-session noise.
    share, person = patients["P01"].trends[SHARE], patients["P01"].trends[PERSON]
    assert share.trend_beyond_noise and share.slope_ci[1] < 0
    assert share.change_since_first < -15.0
    assert person.trend_beyond_noise and person.slope_ci[0] > 0
    assert person.latest > 1.5 * person.first
    # P02 stays at 0.3: neither changes beyond the noise.
    for key in (SHARE, PERSON):
        t = patients["P02"].trends[key]
        assert not t.first_beyond_noise and not t.previous_beyond_noise, key
        assert abs(t.change_since_first) < (1.0 if key == SHARE else 0.05), key
