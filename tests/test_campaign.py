"""Monte Carlo campaigns: local workers, interruption and resume, Dask, exact replay, and
the faults a campaign meets (torn results, Ctrl-C, killed processes, two writers, changed
files, bad input), injected into real processes where they are process faults."""

import csv
import fcntl
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from processes import alive, children, cmdline, drake_pfl_command, needs_proc

from drake_pfl.checks import ConfigError
from drake_pfl.scenario import load_scenario
from drake_pfl.studies.campaign import (
    FIELDS,
    CampaignError,
    execute_run,
    load_campaign,
    read_results,
    run_campaign,
    sample_run,
    summarize,
)
from drake_pfl.studies.simulate import simulate

# One xdist worker runs this module's tests one after the other (pyproject.toml's addopts): its
# real processes (2 workers each), signals and timings are not run beside the other such module.
pytestmark = pytest.mark.xdist_group("processes")

CAMPAIGN = """\
base: {base}
runs: 5
seed: 7
duration: 0.3
perturbations:
  load_mass: {{distribution: uniform, low: 1.0, high: 5.0}}
  platform_inertia_scale: {{distribution: log_uniform, low: 0.5, high: 2.0}}
  wind_speed: {{distribution: uniform, low: 0.0, high: 5.0}}
  wind_direction_deg: {{distribution: uniform, low: -180.0, high: 180.0}}
  initial_q_std: 0.05
max_final_abs_q: 0.6
worst_cases: 2
"""


def quiet(message):
    pass


@pytest.fixture
def campaign_file(tmp_path, diagrams_dir):
    path = tmp_path / "campaign.yaml"
    path.write_text(CAMPAIGN.format(base=diagrams_dir / "case_a.yaml"))
    return path


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """An uninterrupted campaign: its file and its output folder."""
    tmp = tmp_path_factory.mktemp("straight")
    path = tmp / "campaign.yaml"
    path.write_text(CAMPAIGN.format(base=Path(__file__).parent.parent / "diagrams" / "case_a.yaml"))
    run_campaign(path, tmp / "out", workers=2, progress=quiet)
    return path, tmp / "out"


def rows_without_times(path):
    with path.open(newline="") as f:
        rows = ({k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f))
        return sorted(rows, key=lambda r: int(r["run"]))


def test_a_straight_campaign(straight):
    _, out = straight
    rows = read_results(out / "results.csv")
    assert [r["run"] for r in rows] == [0, 1, 2, 3, 4]
    assert all(r["success"] for r in rows), [r["reason"] for r in rows]
    assert (out / "summary.md").read_text().startswith("# Campaign: 5 runs of 5, 5 succeeded")
    assert (out / "histograms.png").stat().st_size > 5_000
    assert len(list((out / "worst").glob("run_*.yaml"))) == 2


def test_worst_case_files_replay_exactly(straight):
    _, out = straight
    rows = {r["run"]: r for r in read_results(out / "results.csv")}
    worst = sorted((out / "worst").glob("run_*.yaml"))
    assert len(worst) == 2
    for path in worst:
        run = int(path.stem.split("_")[1])
        r = simulate(scenario=load_scenario(path))
        last = r.t >= r.t[-1] - 1.0
        assert np.abs(r.q[last]).max() == pytest.approx(rows[run]["final_abs_q"], rel=1e-12)


def test_torn_and_unparsable_last_rows_are_cut_and_their_runs_redone(straight, tmp_path):
    _, reference = straight
    out = tmp_path / "resumed"
    shutil.copytree(reference, out)
    results = out / "results.csv"
    lines = results.read_bytes().splitlines(keepends=True)
    kept = b"".join(lines[:3])  # the header and two rows
    # A whole line that is no row (glued by an older version), then a row torn by a kill
    # or a full disk.
    results.write_bytes(kept + b"3,not a row\n" + b"2,1234,3.1,,0.9")
    messages = []
    rows = run_campaign(out / "campaign.yaml", out, workers=2, progress=messages.append)  # from its record
    assert any(
        "cut an unparsable last line (it has 2 fields, not 15) and a torn last line (15 bytes without a newline)" in m
        for m in messages
    ), messages
    assert any("3 runs to do, 2 already" in m for m in messages)
    assert results.read_bytes().startswith(kept)  # finished rows untouched
    assert [r["run"] for r in rows] == [0, 1, 2, 3, 4]  # each once
    assert rows_without_times(results) == rows_without_times(reference / "results.csv")
    assert sorted(p.name for p in (out / "worst").iterdir()) == sorted(p.name for p in (reference / "worst").iterdir())


def test_a_bad_line_inside_results_is_refused_not_guessed(straight, tmp_path):
    path, reference = straight
    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:2] + ["x\n"] + lines[2:]))
    with pytest.raises(CampaignError, match=r"results.csv: line 3 is not a result row .*delete that line"):
        run_campaign(path, out, progress=quiet)
    (out / "results.csv").write_text("".join(lines + lines[-1:]))
    with pytest.raises(CampaignError, match=r"line 7 repeats run \d"):
        read_results(out / "results.csv")


def test_a_changed_campaign_or_base_is_refused_on_resume(campaign_file, tmp_path, diagrams_dir):
    out = tmp_path / "out"
    run_campaign(campaign_file, out, limit=0, progress=quiet)  # records the campaign, runs nothing
    assert "seed: 7" in (out / "campaign.yaml").read_text()
    original = campaign_file.read_text()
    campaign_file.write_text(original.replace("seed: 7", "seed: 8"))
    with pytest.raises(CampaignError, match=r"holds the results of a different campaign.*use another --out, or delete"):
        run_campaign(campaign_file, out, limit=0, progress=quiet)
    base = tmp_path / "base.yaml"
    base.write_text((diagrams_dir / "case_a.yaml").read_text())
    campaign_file.write_text(original.replace(str(diagrams_dir / "case_a.yaml"), str(base)))
    run_campaign(campaign_file, out, limit=0, progress=quiet)  # the same base, elsewhere: the same campaign
    base.write_text(base.read_text() + "random_seed: 3\n")
    with pytest.raises(CampaignError, match="different campaign"):
        run_campaign(campaign_file, out, limit=0, progress=quiet)
    # More runs, or another summary size, extend the same campaign (a run depends on (seed, i)).
    campaign_file.write_text(original.replace("runs: 5", "runs: 50").replace("worst_cases: 2", "worst_cases: 9"))
    run_campaign(campaign_file, out, limit=0, progress=quiet)
    # A folder of results without a record of their campaign is not adopted.
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "results.csv").write_text("run\n")
    with pytest.raises(CampaignError, match="no campaign.yaml to tell which campaign made it"):
        run_campaign(campaign_file, legacy, limit=0, progress=quiet)


def test_a_second_writer_is_refused_at_once(campaign_file, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with open(out / "campaign.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # as a running campaign holds it
        start = time.perf_counter()
        with pytest.raises(CampaignError, match=r"another campaign \(process \?\) is writing to .*use another --out"):
            run_campaign(campaign_file, out, progress=quiet)
        assert time.perf_counter() - start < 2.0
    assert not (out / "results.csv").exists()


def test_a_killed_worker_is_a_recorded_failure_and_the_campaign_goes_on(campaign_file, tmp_path):
    campaign_file.write_text(campaign_file.read_text().replace("max_final_abs_q: 0.6", "max_final_abs_q: 1e-9"))
    killed = []

    def kill_a_worker(message):
        if message.startswith("[") and not killed:
            (pid,) = [p for p in children(os.getpid()) if b"spawn_main" in cmdline(p)][:1]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    rows = run_campaign(campaign_file, tmp_path / "out", workers=1, limit=3, progress=kill_a_worker)
    assert [r["run"] for r in rows] == [0, 1, 2] and not any(r["success"] for r in rows)
    died = [r for r in rows if "worker process died during this run (killed by SIGKILL)" in r["reason"]]
    assert len(died) == 1 and died[0]["run"] == 1, [r["reason"] for r in rows]
    assert all("max_final_abs_q" in r["reason"] for r in rows if r not in died)


def test_runs_depend_only_on_seed_and_index(campaign_file):
    config, base = load_campaign(campaign_file)
    a, va = sample_run(config, base, 3)
    b, vb = sample_run(config, base, 3)
    c, vc = sample_run(config, base, 4)
    assert va == vb and a.random_seed == b.random_seed and va != vc
    assert 1.0 <= va["load_mass"] <= 5.0 and a.plant.load_mass == va["load_mass"]


@pytest.mark.slow
def test_the_same_campaign_on_a_dask_cluster_gives_identical_results(straight, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    path, reference = straight
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    with cluster, distributed.Client(cluster) as client:
        run_campaign(path, tmp_path / "dask", scheduler=client, progress=quiet)
    assert rows_without_times(reference / "results.csv") == rows_without_times(tmp_path / "dask" / "results.csv")


def test_an_unreachable_dask_scheduler_is_one_line(campaign_file, tmp_path):
    pytest.importorskip("dask.distributed")
    start = time.perf_counter()
    with pytest.raises(CampaignError, match=r"cannot connect to the Dask scheduler 'tcp://127.0.0.1:9' within 1 s"):
        run_campaign(campaign_file, tmp_path / "out", scheduler="tcp://127.0.0.1:9", connect_timeout=1.0)
    assert time.perf_counter() - start < 10.0
    with pytest.raises(CampaignError, match=r"cannot connect to the Dask scheduler 'not an address'"):
        run_campaign(campaign_file, tmp_path / "out", scheduler="not an address", connect_timeout=1.0)


def test_a_draw_outside_its_domain_is_a_failed_run_with_no_replay(tmp_path, diagrams_dir):
    path = tmp_path / "c.yaml"
    normal = "{distribution: normal, mean: 0.5, std: 1.0}"
    path.write_text(f"base: {diagrams_dir / 'case_a.yaml'}\nperturbations:\n  load_mass: {normal}\n")
    config, base = load_campaign(path)
    # Run i's first draw is the load mass: the first run drawing a negative one.
    draws = [np.random.default_rng([0, i]).normal(0.5, 1.0) for i in range(100)]
    run = next(i for i, m in enumerate(draws) if m <= 0)
    row = execute_run(*(_dump(config), _dump(base)), run)
    assert not row["success"] and "plant.load_mass" in row["reason"] and row["load_mass"] == draws[run]
    summarize(tmp_path, config, base, [{**dict.fromkeys(FIELDS), **row}])
    assert f"| {run} | False | None |" in (tmp_path / "summary.md").read_text()
    assert "| none (campaign run" in (tmp_path / "summary.md").read_text()
    assert not list((tmp_path / "worst").iterdir())


def _dump(x):
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(x)


# Validation: every field before the first run.

# The field named and the bad value quoted (drake_pfl.checks words the rule).
BAD = [
    ("runs: 0", r"field 'runs' .*100000.*got 0"),
    ("runs: 10000000", r"field 'runs' .*100000.*got 10000000"),
    ("runs: many", r"field 'runs' .*integer.*'many'"),
    ("seed: -1", r"field 'seed' .*4294967295.*got -1"),
    ("seed: 4294967296", r"field 'seed' .*4294967295.*got 4294967296"),
    ("duration: 0", r"field 'duration' must be .*positive.*got 0"),
    ("max_final_abs_q: 0", r"field 'max_final_abs_q' must be .*positive.*got 0"),
    ("max_final_abs_q: -0.1", r"field 'max_final_abs_q' must be .*positive.*got -0.1"),
    ("worst_cases: -1", r"field 'worst_cases' .*got -1"),
    ("bogus: 1", r".*'bogus'.*allowed fields.*base, runs"),
]
# perturbations.NAME: DISTRIBUTION -> the message about field 'perturbations.NAME...'
BAD_PERTURBATIONS = [
    ("initial_q_std: -0.1", r"initial_q_std' must be .*got -0.1"),
    (
        "load_mass: {distribution: cauchy}",
        r"load_mass.distribution' is 'cauchy'; allowed values: fixed, uniform, normal, log_uniform",
    ),
    ("load_mass: {distribution: normal, mean: 2, std: -1}", r"load_mass.std' must be .*got -1"),
    ("load_mass: {distribution: uniform, low: 3, high: 2}", r"load_mass.high' must be at least low \(3\), got 2"),
    ("load_mass: {distribution: log_uniform, low: 0, high: 2}", r"load_mass.low' must be .*positive.*got 0"),
    ("wind_speed: {distribution: log_uniform, low: -1, high: 2}", r"wind_speed.low' must be .*positive.*got -1"),
    ("load_mass: {distribution: uniform, low: -1, high: 2}", r"load_mass.low' must be .*positive.*got -1"),
    ("load_mass: {distribution: fixed, value: 0}", r"load_mass.value' must be .*positive.*got 0"),
    ("platform_mass: {distribution: normal, mean: -1, std: 0.1}", r"platform_mass.mean' must be .*positive.*got -1"),
    ("wind_speed: {distribution: uniform, low: -1, high: 2}", r"wind_speed.low' must be .*got -1"),
    ("load_mass: {distribution: uniform, low: 1}", r"load_mass.high' is required by a uniform distribution"),
    (
        "load_mass: {distribution: uniform, low: 1, high: 2, mean: 1}",
        r"load_mass.mean' is not a parameter of a uniform distribution \(it takes low, high\)",
    ),
    ("load_mass: {distribution: normal, mean: .nan, std: 1}", r"load_mass.mean' must be a .*finite number"),
    ("wind_direction_deg: {value: 90}", r"wind_direction_deg' needs wind_speed"),
    ("load_mass: {distribution: uniform, lo: 1, high: 2}", r"load_mass.lo'.*allowed fields"),
]
BAD += [(f"perturbations: {{{line}}}", ".*'perturbations." + match) for line, match in BAD_PERTURBATIONS]


@pytest.mark.parametrize("line, match", BAD, ids=[b[0] for b in BAD])
def test_bad_campaign_fields_are_refused_before_any_run(line, match, tmp_path, diagrams_dir):
    path = tmp_path / "c.yaml"
    path.write_text(f"base: {diagrams_dir / 'case_a.yaml'}\n{line}\n")
    with pytest.raises(ConfigError, match="^" + re.escape(f"{path}: ") + match) as e:
        run_campaign(path, tmp_path / "out", progress=quiet)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "out").exists()


def test_bad_campaign_files(tmp_path, diagrams_dir):
    path = tmp_path / "c.yaml"
    path.write_text("runs: 3\n")
    with pytest.raises(ConfigError, match="field 'base' is required .the base scenario file"):
        load_campaign(path)
    with pytest.raises(ConfigError, match="not found"):
        load_campaign(tmp_path / "none.yaml")
    path.write_text(f"base: {diagrams_dir / 'case_a.yaml'}\nruns: 3\nruns: 4\n")
    twice = "^" + re.escape(str(path)) + r":3:1: not valid YAML: field 'runs' is given twice$"
    with pytest.raises(ConfigError, match=twice):
        load_campaign(path)
    path.write_text(f"base: {diagrams_dir / 'case_a.yaml'}\nperturbations:\n  load_mass: {{distribution: uniform\n")
    with pytest.raises(ConfigError, match="^" + re.escape(str(path)) + r":\d+:\d+: not valid YAML: [^\n]+$"):
        load_campaign(path)
    path.write_text("base: missing.yaml\n")
    with pytest.raises(ConfigError, match="missing.yaml"):
        load_campaign(path)
    path.write_text(f"base: {diagrams_dir / 'case_a.yaml'}\n")
    config, base = load_campaign(path, runs=7)
    assert config.runs == 7 and base.duration == load_scenario(diagrams_dir / "case_a.yaml").duration
    with pytest.raises(ConfigError, match="field 'runs' .*got 0"):
        load_campaign(path, runs=0)
    with pytest.raises(CampaignError, match="workers must be an integer from 1 to 256, got 0"):
        run_campaign(path, tmp_path / "out", workers=0, progress=quiet)


# Process faults on the real command.


def start_long_campaign(campaign_file, out, rows=2):
    campaign_file.write_text(campaign_file.read_text().replace("runs: 5", "runs: 200"))
    proc = subprocess.Popen(
        drake_pfl_command() + ["campaign", str(campaign_file), "--out", str(out), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own group
    )
    results = out / "results.csv"
    deadline = time.monotonic() + 90.0
    while not (
        len(workers := [p for p in children(proc.pid) if b"spawn_main" in cmdline(p)]) == 2
        and (rows == 0 or results.exists() and results.read_text().count("\n") >= rows + 1)  # and the header
    ):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    return proc, workers + [p for p in children(proc.pid) if p not in workers]  # and the resource tracker


@needs_proc
def test_ctrl_c_stops_at_once_keeps_the_rows_and_leaves_no_worker(campaign_file, tmp_path):
    out = tmp_path / "out"
    proc, workers = start_long_campaign(campaign_file, out)
    second = subprocess.run(
        drake_pfl_command() + ["campaign", str(campaign_file), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert second.returncode == 1
    assert second.stderr.count("\n") == 1 and f"another campaign (process {proc.pid}) is writing to" in second.stderr
    start = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C at a terminal: to the workers too
    stdout, stderr = proc.communicate(timeout=30)
    assert time.monotonic() - start < 5.0
    assert proc.returncode == 130 and stderr == "drake-pfl: interrupted\n"
    rows = read_results(out / "results.csv")
    assert 2 <= len(rows) < 200 and f"interrupted; {len(rows)} of 200 runs are in" in stdout
    assert alive(workers) == []
    assert (out / "results.csv").read_bytes().endswith(b"\n")  # whole rows only


@needs_proc
@pytest.mark.slow
def test_a_campaign_interrupted_by_ctrl_c_resumes_to_the_straight_rows(campaign_file, tmp_path, straight):
    out = tmp_path / "out"
    proc, _ = start_long_campaign(campaign_file, out)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=30)
    assert proc.returncode == 130
    # Resumed as far as the straight campaign (5 runs: the run count may change), it has
    # the straight campaign's rows.
    run_campaign(campaign_file, out, runs=5, progress=quiet)
    first = [r for r in rows_without_times(out / "results.csv") if int(r["run"]) < 5]
    assert first == rows_without_times(straight[1] / "results.csv")


@needs_proc
def test_a_killed_campaign_takes_its_workers_with_it(campaign_file, tmp_path):
    proc, workers = start_long_campaign(campaign_file, tmp_path / "out", rows=1)  # the workers are set up
    proc.kill()
    proc.wait(timeout=10)
    assert alive(workers) == []


def test_the_command_prints_one_line_for_a_broken_campaign_file(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("base: case_a.yaml\nruns: [1,\n")
    command = drake_pfl_command() + ["campaign", str(path), "--out", str(tmp_path / "out")]
    r = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert re.match(re.escape(f"drake-pfl: error: {path}:") + r"\d+:\d+: not valid YAML: ", r.stderr)


def test_a_scheduler_without_workers_is_one_line_not_a_hang(tmp_path):
    """A loopback Dask scheduler with no worker: the campaign refuses after the timeout."""
    import time

    distributed = pytest.importorskip("dask.distributed")
    from drake_pfl.checks import ConfigError

    campaign = tmp_path / "c.yaml"
    (tmp_path / "base.yaml").write_text("duration: 0.2\n")
    campaign.write_text("base: base.yaml\nruns: 1\n")
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=None, processes=True) as cluster:
        start = time.perf_counter()
        with pytest.raises(ConfigError, match=r"has no workers \(none joined within 2 s\)"):
            run_campaign(campaign, tmp_path / "out", scheduler=cluster.scheduler_address, connect_timeout=2.0)
        assert time.perf_counter() - start < 30
