"""The command line: output, files written, and one-line errors with exit status 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

import aanexo
from aanexo.cli import main


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aanexo", *args], capture_output=True, text=True)


def test_model_show_default_is_paper(capsys):
    assert main(["model", "show"]) == 0
    out = capsys.readouterr().out
    assert "model 'paper': 4 revolute joints" in out
    assert "forearm" in out and "warning: links[3] (forearm).inertia" in out


def test_model_check_prints_warnings_on_stderr(capsys):
    assert main(["model", "check", "paper"]) == 0
    cap = capsys.readouterr()
    assert "paper: ok (4 joints, 2 warnings)" in cap.out
    assert cap.err.count("warning:") == 2


def test_export_urdf_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "sub" / "paper.urdf"
    assert main(["model", "export-urdf", "-o", str(out)]) == 0
    assert aanexo.Model.from_urdf(out).dof == 4
    assert main(["model", "show", str(out)]) == 0
    assert "stated as urdf" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["model", "show", "missing.toml"], "missing.toml: no such file"),
        (["model", "check", "robot.xml"], "robot.xml: expected a .toml or .urdf"),
        (["model", "show", "paperr"], "expected a .toml or .urdf model file or a bundled name"),
    ],
)
def test_user_errors_are_one_line_with_status_2(args, fragment):
    r = run(*args)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in r.stderr


def test_bad_model_file_is_one_line_with_status_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(aanexo._core.PAPER_MODEL_TOML.replace("mass = 0.425", "mass = -1.0"))
    r = run("model", "check", str(bad))
    assert r.returncode == 2
    assert r.stderr.strip() == (
        f"aanexo: error: {bad}: links[3] (forearm).mass: must be > 0 kg, got -1"
    )


def test_bad_command_line_is_status_2():
    r = run("model", "export-urdf")  # missing -o
    assert r.returncode == 2 and "required: -o/--output" in r.stderr
    r = run("nonsense")
    assert r.returncode == 2


def test_unwritable_output_is_one_line_with_status_2(tmp_path):
    target = tmp_path / "dir.urdf"
    target.mkdir()
    r = run("model", "export-urdf", "-o", str(target))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "is a directory, expected a file name" in r.stderr


def test_fis_show_and_eval(capsys):
    assert main(["fis", "show", "paper"]) == 0
    out = capsys.readouterr().out
    assert "3. if error is M and effort is High then lambda is Low (weight 1)" in out
    assert main(["fis", "eval", "paper", "0", "90"]) == 0
    assert capsys.readouterr().out.strip() == "lambda = 1.692745456"
    assert main(["fis", "eval", "paper", "4", "50"]) == 0
    cap = capsys.readouterr()
    assert "input 'error' = 4 is outside its range" in cap.err


def test_fis_eval_csv(tmp_path, capsys):
    src = tmp_path / "in.csv"
    src.write_text("effort,error,note\n90,0,a\n50,0.01,b\n10,-0.2,c\n")
    out = tmp_path / "out" / "lam.csv"
    assert main(["fis", "eval", "paper", "--csv", str(src), "-o", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "error,effort,lambda,flags"
    fis = aanexo.FuzzySystem.paper()
    row = lines[3].split(",")
    assert float(row[2]) == fis.evaluate([-0.2, 10])[0] and row[3] == "0"


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["fis", "eval", "paper", "1"], "expected 2 values (error, effort), got 1"),
        (["fis", "show", "none.fis"], "none.fis: no such file"),
        (["fis", "eval", "paper", "--csv", "none.csv", "-o", "x.csv"], "none.csv: no such file"),
        (["fis", "eval", "paper", "--csv", "in.csv"], "--csv needs -o/--output"),
        (["fis", "surface", "paper", "-o", "s.png", "--inputs", "0", "0"], "two different inputs"),
    ],
)
def test_fis_user_errors(args, fragment, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = run(*args)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr


def test_fis_eval_csv_bad_cells(tmp_path):
    src = tmp_path / "in.csv"
    src.write_text("error,effort\n0,50\n0.1,lots\n")
    r = run("fis", "eval", "paper", "--csv", str(src), "-o", str(tmp_path / "o.csv"))
    assert r.returncode == 2
    assert r.stderr.strip().endswith("row 3, column 'effort': 'lots' is not a number")
    src.write_text("error\n0\n")
    r = run("fis", "eval", "paper", "--csv", str(src), "-o", str(tmp_path / "o.csv"))
    assert r.returncode == 2 and "no column 'effort' (columns: error)" in r.stderr


def test_fis_surface_writes_png(tmp_path):
    out = tmp_path / "surface.png"
    assert (
        main(["fis", "surface", "paper", "-o", str(out), "--points", "31", "--xlim", "-0.1", "0.1"])
        == 0
    )
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_import_and_help_load_neither_scipy_nor_matplotlib():
    """Every study worker starts the command line: scipy and matplotlib load only when a
    computation needs them (the start-up time itself is a benchmark, not a test)."""
    import subprocess
    import sys

    code = (
        "import sys, aanexo, aanexo.cli\n"
        "try:\n    aanexo.cli.main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('scipy', 'matplotlib', 'can', 'pylsl', 'mcap') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_reproduce_draws_the_report_s_default_number_of_plants(monkeypatch, tmp_path, capsys):
    from aanexo import report

    asked = []

    def reproduce(out, progress, robustness_runs):
        asked.append(robustness_runs)
        return tmp_path / "report.md"

    monkeypatch.setattr(report, "reproduce", reproduce)
    assert main(["reproduce", "--out", str(tmp_path), "-q"]) == 0
    assert main(["reproduce", "--out", str(tmp_path), "-q", "--robustness-runs", "1000"]) == 0
    assert asked == [report.ROBUSTNESS_RUNS, 1000]
    assert main(["reproduce", "--out", str(tmp_path), "--robustness-runs", "-1"]) == 2
    assert "--robustness-runs: expected 0 or more, got -1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "--help"])
    assert f"(default: {report.ROBUSTNESS_RUNS};" in " ".join(capsys.readouterr().out.split())
