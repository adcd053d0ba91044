"""Faults injected into real `drake-pfl simulate` processes, and the run folder as a unit.

A run's folder is written whole (drake_pfl/studies/outputs.py): these tests kill a writer with
SIGKILL in the middle of writing, fill its disk, point --out at a file, a folder of other files
and a read-only mount, run two writers into one folder at once, and stop a run with estimated
feedback at t = 0, and check what is left on disk and what the user is told (one line on
stderr, exit status 1). The mounts are small tmpfs file systems (root, as the suite runs here);
where mounting is not permitted those tests are skipped with the reason.
"""

import contextlib
import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drake_pfl.apps.cli import main as cli_main
from drake_pfl.checks import ConfigError
from drake_pfl.io import json_safe, replace_dir, write_json
from drake_pfl.scenario import load_scenario
from drake_pfl.studies.outputs import MANIFEST, check_run, prepare_output_dir, remove_leftovers, write_run
from drake_pfl.studies.simulate import simulate

CONSOLE_SCRIPT = Path(sys.executable).with_name("drake-pfl")
COMMAND = [str(CONSOLE_SCRIPT)] if CONSOLE_SCRIPT.exists() else [sys.executable, "-m", "drake_pfl.apps.cli"]
# A run this long would take hours: a command that fails fast with it checked --out first.
NEVER_ENDING = "100000"
FAST_S = 60.0  # generous for starting Python and importing Drake on a loaded machine


def cli(*args, timeout=120.0) -> subprocess.CompletedProcess:
    return subprocess.run([*COMMAND, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def start(*args) -> subprocess.Popen:
    return subprocess.Popen([*COMMAND, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def one_error_line(proc, pattern: str) -> str:
    """The process failed with exit status 1 and exactly one `drake-pfl: error:` line
    matching `pattern` on stderr (no traceback)."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("drake-pfl: error: "), lines[0]
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


def fails_before_simulating(*args, pattern: str) -> str:
    """`simulate case_a` with a run of hours fails at once with one line: --out was checked
    before the simulation."""
    start_time = time.perf_counter()
    try:
        proc = cli("simulate", "case_a", "--duration", NEVER_ENDING, *args, timeout=FAST_S)
    except subprocess.TimeoutExpired:
        pytest.fail(
            f"{' '.join(map(str, args))}: still running after {FAST_S:g} s: "
            "the output folder is not checked before simulating"
        )
    assert time.perf_counter() - start_time < FAST_S
    assert "simulated" not in proc.stdout
    return one_error_line(proc, pattern)


def strict_json(path: Path):
    """JSON as the standard has it: NaN and Infinity are refused."""

    def refuse(name):
        raise AssertionError(f"{path.name} holds {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def assert_one_whole_run(out: Path) -> dict:
    """`out` holds exactly one run, whole: the files its manifest lists and no other, each with
    the listed size and SHA-256, and a summary and trajectory of that same run. Returns the
    summary."""
    manifest = strict_json(out / MANIFEST)
    assert sorted(os.listdir(out)) == sorted([*manifest["files"], MANIFEST])
    for name, entry in manifest["files"].items():
        data = (out / name).read_bytes()
        assert len(data) == entry["bytes"], name
        assert hashlib.sha256(data).hexdigest() == entry["sha256"], name
    summary = strict_json(out / "summary.json")
    assert (summary["outcome"], summary["reason"], summary["sim_time_s"]) == (
        manifest["outcome"],
        manifest["reason"],
        manifest["sim_time_s"],
    )
    with np.load(out / "trajectory.npz") as trajectory:
        t, q = trajectory["t"], trajectory["q"]
    assert len(t) == manifest["samples"]
    if summary["outcome"] == "completed":
        assert abs(t[-1] - summary["sim_time_s"]) < 1e-9
        np.testing.assert_allclose(q[-1], summary["final_q"], rtol=0, atol=0)
    assert check_run(out) == manifest  # the package's own check agrees
    return summary


def hidden_entries(folder: Path) -> list[str]:
    return sorted(e for e in os.listdir(folder) if e.startswith("."))


@contextlib.contextmanager
def tmpfs(path: Path, options: str):
    """A small tmpfs mounted at `path` for the block; skips the test where mounting is not
    permitted (not root, no CAP_SYS_ADMIN)."""
    path.mkdir(parents=True, exist_ok=True)
    command = ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)]
    try:
        mounted = subprocess.run(command, capture_output=True, text=True)
    except FileNotFoundError:
        pytest.skip("no mount command here: the check needs a small tmpfs")
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.strip() or 'mount failed'}): the check needs one")
    try:
        yield path
    finally:
        if subprocess.run(["umount", str(path)]).returncode != 0:
            subprocess.run(["umount", "-l", str(path)], check=True)  # busy: detach it now


def wait_for(predicate, proc, what: str, timeout=120.0):
    """Polls `predicate` every millisecond until it holds; fails if `proc` ends first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended (exit {proc.returncode}) before {what}: {proc.stderr.read()}")
        time.sleep(0.001)
    proc.kill()
    pytest.fail(f"no {what} within {timeout:g} s")


def partial_folders(parent: Path, name: str, pid: int) -> list[Path]:
    return [parent / e for e in os.listdir(parent) if e.startswith(f".{name}.partial-{pid}-")]


def kill_while_writing(out: Path, duration: str, files_before_kill: set[str]) -> Path:
    """Starts a run into `out`, SIGKILLs it once its partial folder holds `files_before_kill`,
    and returns that partial folder."""
    proc = start("simulate", "case_a", "--duration", duration, "--out", out)
    try:

        def ready():
            try:
                found = partial_folders(out.parent, out.name, proc.pid)
                return bool(found) and files_before_kill <= set(os.listdir(found[0]))
            except FileNotFoundError:  # it was renamed into place meanwhile
                return False

        wait_for(ready, proc, f"its partial folder held {sorted(files_before_kill)}")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    (partial,) = partial_folders(out.parent, out.name, proc.pid)
    return partial


@pytest.fixture(scope="module")
def earlier_run():
    """A 0.2 s run of case_a, simulated in this process: the earlier run in a folder."""
    scenario = load_scenario("case_a")
    scenario.duration = 0.2
    return simulate(scenario=scenario)


@pytest.mark.parametrize("name", ["case_a_thrusters", "case_a_estimated"])
def test_every_file_a_run_writes_is_one_the_next_run_replaces(tmp_path, name):
    """A run with thrusters (thrusts.png) or an estimator (estimate.npz, estimation_error.png)
    written twice into one folder: the second replaces the first, and every file the manifest
    lists is one that marks an earlier run's folder (the thrusters' figure once did not, so a
    second `drake-pfl simulate case_a_thrusters` refused its own folder)."""
    from drake_pfl.studies.outputs import RUN_FILES

    scenario = load_scenario(name)
    scenario.duration = 0.05
    result = simulate(scenario=scenario)
    out = tmp_path / "run"
    write_run(result, out)
    listed = set(json.loads((out / MANIFEST).read_text())["files"])
    assert listed <= set(RUN_FILES) and set(os.listdir(out)) <= set(RUN_FILES)
    assert ("thrusts.pdf" in listed) == (name == "case_a_thrusters")
    assert ("estimation_error.pdf" in listed) == (name == "case_a_estimated")
    write_run(result, out)  # the earlier run's folder, replaced as a whole
    assert json.loads((out / MANIFEST).read_text())["files"].keys() == listed


def test_a_run_killed_while_writing_leaves_the_earlier_run_whole(tmp_path, earlier_run):
    out = tmp_path / "run"
    write_run(earlier_run, out)
    earlier = assert_one_whole_run(out)
    earlier_manifest = (out / MANIFEST).read_bytes()
    assert earlier["sim_time_s"] == pytest.approx(0.2, abs=1e-9)

    partial = kill_while_writing(out, "0.3", {"summary.json", "trajectory.npz"})
    # The new run's summary was written, but only into the hidden partial folder.
    assert strict_json(partial / "summary.json")["sim_time_s"] == pytest.approx(0.3, abs=1e-9)
    assert not (partial / MANIFEST).exists()
    assert (out / MANIFEST).read_bytes() == earlier_manifest
    assert assert_one_whole_run(out) == earlier

    # The next run replaces the earlier one whole and removes the dead writer's partial folder.
    write_run(earlier_run, out)
    assert assert_one_whole_run(out)["sim_time_s"] == pytest.approx(0.2, abs=1e-9)
    assert os.listdir(tmp_path) == ["run"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "files_before_kill",
    [set(), {"summary.json"}, {"trajectory.npz", "joint_angles.png"}, {"wrench.png"}],
)
def test_a_first_run_killed_at_any_point_leaves_no_run_folder(tmp_path, files_before_kill):
    out = tmp_path / "run"
    partial = kill_while_writing(out, "0.3", files_before_kill)
    assert not out.exists()
    assert partial.name.startswith(".run.partial-")
    assert remove_leftovers(out) == [partial]
    assert os.listdir(tmp_path) == []


def test_out_on_a_file_fails_before_simulating_with_one_line(tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("mine\n")
    fails_before_simulating("--out", target, pattern=r"--out .*notes\.txt: is a file, not a folder$")
    assert os.listdir(tmp_path) == ["notes.txt"] and target.read_text() == "mine\n"


@pytest.fixture
def no_simulation(monkeypatch):
    """The CLI in this process, with simulate() replaced by a failure: a command that gets
    past it has not checked its output folder first."""
    import drake_pfl.studies.simulate

    def refuse(**kwargs):
        raise AssertionError("simulate() was called before the output folder was checked")

    monkeypatch.setattr(drake_pfl.studies.simulate, "simulate", refuse)


def cli_here(capsys, *args) -> str:
    """`drake-pfl simulate case_a ARGS` run in this process: exit 1 and its one error line."""
    assert cli_main(["simulate", "case_a", *map(str, args)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.strip().splitlines()
    assert line.startswith("drake-pfl: error: ")
    return line


def test_bad_out_folders_are_refused_before_simulating(tmp_path, capsys, no_simulation):
    (tmp_path / "notes.txt").write_text("mine\n")
    assert re.search(r"notes\.txt is a file, not a folder$", cli_here(capsys, "--out", tmp_path / "notes.txt" / "run"))
    # A folder that looks like a run but holds a stranger is not replaced.
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text("{}\n")
    (mine / "thesis.tex").write_text("mine\n")
    line = cli_here(capsys, "--out", mine)
    assert re.search(r"holds 'thesis\.tex', so it is not an earlier run's folder", line), line
    assert sorted(os.listdir(mine)) == ["summary.json", "thesis.tex"]
    assert sorted(os.listdir(tmp_path)) == ["mine", "notes.txt"]


def test_out_on_a_read_only_file_system_is_refused_before_simulating(tmp_path, capsys, no_simulation):
    # Root writes through chmod 0o555, so the read-only folder is a read-only mount.
    with tmpfs(tmp_path / "ro", "size=64k,ro") as ro:
        line = cli_here(capsys, "--out", ro / "run")
        assert re.search(r"--out .*ro/run: cannot write in .*ro \(Read-only file system\)$", line), line
        assert re.search(r"is a mount point", cli_here(capsys, "--out", ro))
        assert os.listdir(ro) == []


def test_a_full_disk_gives_one_line_and_keeps_the_earlier_run_whole(tmp_path, earlier_run):
    # 300 KiB holds one short run of case_a (about 200 KiB on tmpfs) but not a second beside it.
    with tmpfs(tmp_path / "small", "size=300k") as disk:
        out = disk / "run"
        write_run(earlier_run, out)
        earlier = assert_one_whole_run(out)
        proc = cli("simulate", "case_a", "--duration", "0.3", "--out", out)
        one_error_line(proc, r"No space left on device: the run was not saved and this folder is unchanged")
        assert assert_one_whole_run(out) == earlier
        assert os.listdir(disk) == ["run"]  # no partial folder, no temporary file


def test_two_runs_into_one_folder_at_once_leave_exactly_one_run(tmp_path):
    out = tmp_path / "run"
    procs = [start("simulate", "case_a", "--duration", d, "--out", out) for d in ("0.3", "0.25")]
    for proc in procs:
        proc.wait(timeout=120)
        assert proc.returncode == 0, proc.stderr.read()
    summary = assert_one_whole_run(out)
    assert min(abs(summary["sim_time_s"] - d) for d in (0.3, 0.25)) < 1e-9
    assert os.listdir(tmp_path) == ["run"]


@pytest.mark.slow
def test_many_concurrent_writers_never_mix(tmp_path):
    out = tmp_path / "run"
    durations = ("0.3", "0.25", "0.2")
    for _ in range(2):
        procs = [start("simulate", "case_a", "--duration", d, "--out", out) for d in durations]
        for proc in procs:
            proc.wait(timeout=300)
            assert proc.returncode == 0, proc.stderr.read()
        summary = assert_one_whole_run(out)
        assert min(abs(summary["sim_time_s"] - float(d)) for d in durations) < 1e-9
        assert os.listdir(tmp_path) == ["run"]


def test_estimated_feedback_stopped_at_t0_keeps_its_reason_and_writes_strict_json(tmp_path):
    # Within 4e-8 rad of the singular q2 = pi/2: the PFL law refuses at the first sample.
    scenario = tmp_path / "singular_estimated.yaml"
    scenario.write_text("initial_state:\n  q: [0.1, 1.5707963, 0.4, -0.1, -0.2]\nfeedback: estimated\nduration: 0.3\n")
    out = tmp_path / "run"
    proc = cli("simulate", scenario, "--out", out)
    line = one_error_line(
        proc, r"simulation controller refused: stopped at t = 0\.0000 s: PflController: .*ill-conditioned"
    )
    summary = assert_one_whole_run(out)
    assert summary["outcome"] == "controller_refused"
    assert summary["reason"].startswith("stopped at t = 0.0000 s") and " ".join(summary["reason"].split()) in line
    assert summary["sim_time_s"] == 0.0
    assert summary["estimation_rms"] == {"q_rad": [None] * 5, "v_rad_per_s": [None] * 5}
    assert summary["response_time_s"] == [None] * 5
    assert {"estimate.npz", "joint_angles.png", "wrench.png"} <= set(os.listdir(out))
    # The estimation error of one non-finite sample is drawn, or its absence is explained.
    manifest = strict_json(out / MANIFEST)
    assert "estimation_error.png" in manifest["files"] or "estimation_error.png" in manifest.get("not_drawn", {})


# The pieces, in this process.


def test_json_safe_turns_every_non_finite_number_into_null():
    data = {
        "a": math.nan,
        "b": [1.0, -math.inf, np.float64("nan")],
        "c": np.array([[1.5, np.inf]]),
        "d": (np.int64(3), True, None, "x"),
        4: np.float32(2.5),
    }
    assert json_safe(data) == {
        "a": None,
        "b": [1.0, None, None],
        "c": [[1.5, None]],
        "d": [3, True, None, "x"],
        "4": 2.5,
    }
    path = Path(os.devnull)
    write_json(path, data)  # would raise ValueError (allow_nan=False) without the conversion


def test_prepare_output_dir_refuses_what_cannot_be_a_run_folder(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match=r"^--out .*file: is a file, not a folder$"):
        prepare_output_dir(tmp_path / "file", what="--out")
    with pytest.raises(ConfigError, match=r"file is a file, not a folder|Not a directory"):
        prepare_output_dir(tmp_path / "file" / "sub" / "run")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "data.csv").write_text("1\n")
    with pytest.raises(ConfigError, match=r"holds 'data\.csv', so it is not an earlier run's folder"):
        prepare_output_dir(tmp_path / "mine")
    # Without `replace` a folder of other files is a place to write into.
    assert prepare_output_dir(tmp_path / "mine", replace=False) == tmp_path / "mine"
    # An absent folder's parents are made; nothing else is left behind.
    assert prepare_output_dir(tmp_path / "a" / "b" / "run") == tmp_path / "a" / "b" / "run"
    assert os.listdir(tmp_path / "a" / "b") == []
    assert not hidden_entries(tmp_path)


def test_replace_dir_without_an_atomic_exchange_still_replaces_whole(tmp_path, monkeypatch):
    import drake_pfl.io as io

    old, new = tmp_path / "run", tmp_path / ".run.partial-1-x"
    for folder, text in ((old, "old"), (new, "new")):
        folder.mkdir()
        (folder / "summary.json").write_text(text)
    (old / "only_in_old.npz").write_text("old")
    monkeypatch.setattr(io, "exchange_paths", lambda a, b: False)  # as on a file system without it
    replace_dir(new, old, aside=tmp_path / ".run.old-1-x")
    assert os.listdir(old) == ["summary.json"] and (old / "summary.json").read_text() == "new"
    assert os.listdir(tmp_path) == ["run"]


def test_an_earlier_versions_run_folder_is_replaced_whole_and_a_mix_is_detected(tmp_path, earlier_run):
    out = tmp_path / "run"
    out.mkdir()
    # An older version's run (no manifest) with a temporary file its crash left behind.
    for name in ("summary.json", "trajectory.npz", "wrench.png", ".trajectory.npz.0a1b2c3d.npz"):
        (out / name).write_text("old\n")
    write_run(earlier_run, out)
    assert assert_one_whole_run(out)["sim_time_s"] == pytest.approx(0.2, abs=1e-9)
    assert not hidden_entries(out) and os.listdir(tmp_path) == ["run"]
    # A folder mixing two runs' files fails the manifest's check.
    (out / "summary.json").write_text((out / "summary.json").read_text().replace('"completed"', '"diverged"'))
    with pytest.raises(ConfigError, match=r"not a whole run folder: manifest\.json: summary\.json is not the file"):
        check_run(out)
    (out / "estimate.npz").write_text("from another run\n")
    with pytest.raises(ConfigError, match=r"unlisted \['estimate\.npz'\]"):
        check_run(out)
