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
    assert "cannot write" in r.stderr
