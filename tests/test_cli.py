"""The command line: files and JSON it produces, exit status on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from drake_pfl.apps.cli import main
from drake_pfl.studies.reproduce.run import reproduce


def test_simulate_writes_summary_trajectory_and_plots(diagrams_dir, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        ["simulate", str(diagrams_dir / "case_a.yaml"), "--controller", "pfl_s", "--duration", "0.5", "--out", str(out)]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "pfl_s"
    for key in ("final_q", "final_v", "max_abs_u", "peak_q", "response_time_s"):
        assert len(summary[key]) == (3 if key == "max_abs_u" else 5), key
    assert summary["diverged"] is False
    assert summary["sim_time_s"] == pytest.approx(0.5)
    assert summary["wall_time_s"] > 0
    data = np.load(out / "trajectory.npz")
    assert data["q"].shape == (501, 5) and data["u"].shape == (501, 3) and data["t"][-1] == pytest.approx(0.5)
    np.testing.assert_allclose(data["q"][-1], summary["final_q"])
    for png in ("joint_angles.png", "wrench.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in capsys.readouterr().out
    assert not list(out.glob(".*")), "temporary files left behind"


def test_simulate_with_meshcat_saves_a_recording(diagrams_dir, tmp_path):
    out = tmp_path / "mc"
    assert (
        main(
            [
                "simulate",
                str(diagrams_dir / "planar_2dof.yaml"),
                "--duration",
                "0.2",
                "--out",
                str(out),
                "--meshcat",
                "--no-wait",
            ]
        )
        == 0
    )
    html = (out / "meshcat.html").read_text()
    assert "<html" in html.lower() and "animation" in html.lower()


def test_linearize_json(diagrams_dir, tmp_path, capsys):
    plot = tmp_path / "poles.png"
    assert (
        main(
            [
                "linearize",
                str(diagrams_dir / "planar_2dof.yaml"),
                "--controller",
                "pfl_s",
                "--json",
                "--plot",
                str(plot),
            ]
        )
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["controller"] == "pfl_s"
    assert len(data["continuous"]["poles"]) == 4 and len(data["discrete"]["eigenvalues"]) == 4
    assert abs(data["continuous"]["max_real"]) < 1e-6  # the imaginary-axis pair
    assert data["discrete"]["max_abs"] == pytest.approx(1.0, abs=1e-6)
    assert plot.stat().st_size > 10_000


def test_bad_input_exits_nonzero_with_one_line(diagrams_dir, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  Kpy: [1, 2]\n")
    proc = subprocess.run(
        [sys.executable, "-m", "drake_pfl.apps.cli", "simulate", str(bad), "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "field 'controller.Kpy' has 2 entries" in lines[0]


def test_diverged_simulation_exits_nonzero(diagrams_dir, tmp_path, capsys):
    slow = tmp_path / "slow.yaml"
    slow.write_text((diagrams_dir / "case_a.yaml").read_text() + "controller:\n  rate_hz: 20\nduration: 10\n")
    out = tmp_path / "d"
    assert main(["simulate", str(slow), "--out", str(out)]) == 1
    assert "simulation diverged" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["diverged"] is True


@pytest.mark.slow  # a whole reproduce of the planar case (test_claims covers the verdicts quickly)
def test_reproduce_reports_every_claim_with_a_verdict(diagrams_dir, tmp_path, capsys):
    claims = reproduce(tmp_path, ["planar_2dof"])
    assert len(claims) == 4 and all(c["match"] is True for c in claims)
    report = (tmp_path / "report.md").read_text()
    assert report.count("| planar_2dof |") >= 4 and "matches" in report
    assert (tmp_path / "planar_2dof" / "poles.png").exists()
    assert (tmp_path / "planar_2dof" / "pfl_s" / "summary.json").exists()


def test_linearize_unholdable_reference_exits_with_one_line(tmp_path):
    bad = tmp_path / "far.yaml"
    bad.write_text("reference:\n  q: [0, 1.5, 0, 0, 0]\n")
    proc = subprocess.run(
        [sys.executable, "-m", "drake_pfl.apps.cli", "linearize", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "not (nearly) holdable" in lines[0]


def test_simulate_meshcat_keeps_serving_until_ctrl_c(tmp_path):
    """Without a terminal too: the live view stays up until SIGINT, then the command exits 0."""
    import signal
    import time

    out = tmp_path / "live"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "drake_pfl.apps.cli",
            "simulate",
            "planar_2dof",
            "--duration",
            "0.1",
            "--meshcat",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        lines = []
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            if "keeps serving" in line or not line:
                break
        assert "keeps serving" in lines[-1], lines
        time.sleep(1.0)
        assert proc.poll() is None  # still serving
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert (out / "meshcat.html").exists()
    finally:
        if proc.poll() is None:
            proc.kill()


def test_diagram_says_why_there_is_no_svg(diagrams_dir, tmp_path, capsys, monkeypatch):
    """Without Graphviz's `dot` the command writes the .dot source and says on stderr why no SVG
    is beside it."""
    import shutil

    out = tmp_path / "d" / "case_a.dot"
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["diagram", str(diagrams_dir / "case_a.yaml"), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert out.exists() and not out.with_suffix(".svg").exists()
    assert "no SVG: Graphviz's `dot` is not installed" in captured.err
