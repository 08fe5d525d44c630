"""The Fourier excitation as a scenario's trajectory, and the observer's gain setting."""

from __future__ import annotations

import numpy as np
import pytest

import aanexo
from aanexo.cli import main
from aanexo.scenario import ScenarioError

EXCITE = """
[scenario]
name = "excite"
duration = 42.0

[model]
uncertainty = "none"

[controller]
rate_hz = 250.0
theta = 2.0

[trajectory]
kind = "fourier"
offset_deg = [0, 0, 20, 45]
a = [[0.1, 0.05], [0.1, -0.05], [0.3, 0.1], [0.4, -0.1]]
b = [[0.0, 0.05], [0.05, 0.0], [0.1, -0.1], [0.2, 0.1]]
period_s = 10.0
periods = 4
"""


def scenario(tmp_path, text=EXCITE, name="excite.toml") -> aanexo.Scenario:
    p = tmp_path / name
    p.write_text(text)
    return aanexo.Scenario.load(p)


def test_an_excitation_runs_from_rest_to_rest_and_tracks(tmp_path):
    r = aanexo.simulate(scenario(tmp_path))
    off = np.deg2rad([0, 0, 20, 45])
    np.testing.assert_allclose(r.q_d[0], off, atol=1e-12)
    np.testing.assert_allclose(r.q_d[-1], off, atol=1e-12)  # held after the 40 s
    assert np.abs(r.qd_d[0]).max() < 1e-12 and np.abs(r.qd_d[-1]).max() < 1e-12
    # The amplitude grows over the first period: its first quarter moves far less.
    t = r.t
    start, second = (t < 2.5), (t >= 10) & (t < 20)
    swing = np.abs(r.q_d - off)
    assert swing[start].max() < 0.25 * swing[second].max()
    assert max(r.metrics["error_max"]) < 1e-3  # the sliding mode follows it


def test_bad_excitations_are_one_line_errors(tmp_path, capsys):
    bad = EXCITE.replace("period_s = 10.0", "period_s = 10.001")
    with pytest.raises(ScenarioError, match=r"period_s: must be a whole number of ticks at 250 Hz"):
        scenario(tmp_path, bad)
    (tmp_path / "b.toml").write_text(bad)
    assert main(["simulate", str(tmp_path / "b.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "period_s" in err[0]
    no_b = "\n".join(line for line in EXCITE.splitlines() if not line.startswith("b = "))
    with pytest.raises(ScenarioError, match='kind = "fourier" needs offset_deg, a and b'):
        scenario(tmp_path, no_b)
    short = EXCITE.replace("a = [[0.1, 0.05], ", "a = [")
    with pytest.raises(ScenarioError, match="need 4 rows"):
        aanexo.simulate(scenario(tmp_path, short))
    ramp = EXCITE + "ramp_periods = 3\n"
    with pytest.raises(ScenarioError, match="ramp_periods"):
        aanexo.simulate(scenario(tmp_path, ramp))


def test_the_runtime_refuses_a_period_off_its_ticks(tmp_path):
    from aanexo.runtime.errors import SessionError
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.rig import Rig

    sc = scenario(tmp_path, EXCITE.replace("period_s = 10.0", "period_s = 10.004"))
    with pytest.raises(SessionError, match="whole number of ticks at 333 Hz"):
        prepare(sc, Rig.load("paper-x8"), rate=333.0)


def test_the_observer_gain_is_a_setting(tmp_path):
    base = aanexo.Scenario.load("shoulder-elbow-s1").with_overrides({"scenario.duration": 5.0})
    slow = aanexo.simulate(base.with_overrides({"observer.gain": 5.0}))
    fast = aanexo.simulate(base.with_overrides({"observer.gain": [20.0, 20.0, 20.0, 80.0]}))
    default = aanexo.simulate(base)
    # A higher gain follows the elbow's changing torque more closely; the default is 20.
    e = {
        k: np.abs(np.diff(r.tau_ext[:, 3])).sum()
        for k, r in (("slow", slow), ("fast", fast), ("default", default))
    }
    assert e["slow"] < e["default"] < e["fast"]
    np.testing.assert_array_equal(fast.tau_ext[:, 2], default.tau_ext[:, 2])
    with pytest.raises(ScenarioError, match="observer.gain"):
        aanexo.simulate(base.with_overrides({"observer.gain": 0.0}))


def test_simulate_takes_set_and_an_identified_model(tmp_path, capsys):
    heavier = aanexo.Model.paper().with_point_mass(3, 1.0, [0.1, 0.0, 0.0])
    heavier.to_toml(tmp_path / "model.toml")
    out = tmp_path / "out"
    args = ["simulate", "paper-smc", "--out", str(out), "--no-plots", "-q"]
    assert (
        main(
            args
            + [
                "--set",
                f"model.controller={tmp_path / 'model.toml'}",
                "--set",
                "scenario.duration=2",
            ]
        )
        == 0
    )
    assert "2.0 s simulated" in capsys.readouterr().out
    assert main(args + ["--set", "controller.nope=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.nope" in err[0]


def test_the_designs_series_is_the_engines_trajectory():
    from aanexo.identify.excite import Fourier

    rng = np.random.default_rng(3)
    f = Fourier(
        period_s=8.0,
        periods=5,
        ramp_periods=2,
        offset=np.array([0.1, -0.2, 0.3, 0.5]),
        a=rng.normal(0, 0.2, (4, 3)),
        b=rng.normal(0, 0.2, (4, 3)),
    )
    tr = aanexo.Trajectory.fourier(f.offset, f.a, f.b, 8.0, 5, 2)
    t = np.linspace(0.0, 41.0, 2001)
    for ours, engine in zip(f.sample(t), tr.sample(t), strict=True):
        np.testing.assert_allclose(ours, engine, atol=1e-12)


@pytest.mark.parametrize(
    "duration, period, written, why",
    [
        (5.0, 10.0, 30.0, "the shortest there is with periods of 10 s"),
        (64.0, 8.0, 64.0, None),
        (63.0, 10.0, 60.0, "a whole number of periods (6 of 10 s)"),
    ],
)
def test_excite_says_the_duration_it_writes(duration, period, written, why, tmp_path, capsys):
    """``--duration 5`` used to print "designing 5 s" and write 30 s: what is said is what is
    written, and why it differs from what was asked."""
    import tomllib

    out = tmp_path / "e.toml"
    argv = ["excite", "paper", "--out", str(out), "--duration", str(duration)]
    assert main([*argv, "--period", str(period), "--harmonics", "2", "--max-iter", "2"]) == 0
    said = capsys.readouterr()
    assert f"designing {written:g} s of excitation" in said.err
    assert f"wrote {out}: {written:g} s" in said.out
    data = tomllib.loads(out.read_text())
    tr = data["trajectory"]
    assert data["scenario"]["duration"] == written == tr["period_s"] * tr["periods"]
    warned = [x for x in said.err.splitlines() if x.startswith("aanexo: warning: duration")]
    if why is None:
        assert warned == []
    else:
        assert len(warned) == 1 and why in warned[0] and f"{written:g} s" in warned[0]
    assert aanexo.Scenario.load(out).raw["scenario"]["duration"] == written


def test_excite_refuses_a_duration_or_period_it_cannot_design(tmp_path, capsys):
    out = tmp_path / "e.toml"
    for extra, expected in ((["--duration", "-5"], "--duration -5"),
                            (["--period", "0.001"], "--period 0.001")):  # fmt: skip
        assert main(["excite", "paper", "--out", str(out), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and expected in err[0], err
    assert not out.exists()
