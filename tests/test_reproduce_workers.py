"""`drake-pfl reproduce` on local worker processes: the same claims, poles and summaries as in
one process; Ctrl-C, kill -9 of the command and a worker killed, on real processes, leave no
worker behind, no half-written scenario and no hang."""

import json
import os
import signal
import subprocess
import time

import pytest
from processes import alive, cmdline, descendants, drake_pfl_command, needs_proc

from drake_pfl.studies.reproduce.run import default_jobs, reproduce

# One xdist worker runs this module's tests one after the other (pyproject.toml's addopts): its
# real processes (2 workers each), signals and timings are not run beside the other such module.
pytestmark = pytest.mark.xdist_group("processes")


def start_reproduce(out, names=("planar_2dof", "case_a_estimated")):
    """reproduce --quick of `names` on 2 workers, in its own process group; returns once both
    worker processes exist (planar_2dof's quick runs take about 5 s, case_a_estimated's about
    twice that)."""
    proc = subprocess.Popen(
        drake_pfl_command() + ["reproduce", "--quick", "--only", *names, "--jobs", "2", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 90.0
    while len(workers := [p for p in descendants(proc.pid) if b"spawn_main" in cmdline(p)]) < 2:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    return proc, workers


def test_jobs_rule_and_default():
    assert default_jobs() >= 1
    with pytest.raises(ValueError, match="jobs is 0; allowed values: a whole number of at least 1"):
        reproduce("unused", ["planar_2dof"], jobs=0)


def test_the_command_refuses_fewer_than_one_job(tmp_path):
    proc = subprocess.run(
        drake_pfl_command() + ["reproduce", "--jobs", "0", "--out", str(tmp_path / "r")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1 and proc.stderr == "drake-pfl: error: --jobs must be at least 1, got 0\n"


@needs_proc
def test_ctrl_c_stops_the_workers_and_keeps_exactly_the_finished_scenarios(tmp_path):
    """Interrupted once planar_2dof is stored (its key.json, written last by the parent) while
    case_a_estimated still runs: exit 130 within seconds, no worker left, planar_2dof's key.json
    kept (a rerun reuses it), none for case_a_estimated, no report."""
    out = tmp_path / "out"
    proc, workers = start_reproduce(out)
    deadline = time.monotonic() + 120.0
    while not (out / "planar_2dof" / "key.json").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    start = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C at a terminal: to the workers too
    stdout, stderr = proc.communicate(timeout=30)
    assert time.monotonic() - start < 10.0
    assert proc.returncode == 130 and stderr == "drake-pfl: interrupted\n", stderr
    assert alive(workers, within=10.0) == []
    assert "planar_2dof [pfl_c]" in stdout  # its progress lines came before it was stored
    assert sorted(p.parent.name for p in out.rglob("key.json")) == ["planar_2dof"]
    assert not (out / "claims.json").exists()


@needs_proc
def test_a_worker_that_dies_is_one_line_not_a_hang(tmp_path):
    """A worker killed (SIGKILL, as by the out-of-memory killer) while scenarios run: the parent
    stops the other worker and exits 1 with one line naming the unfinished scenarios, instead
    of waiting for ever on a task no pool finishes."""
    out = tmp_path / "out"
    proc, workers = start_reproduce(out)
    deadline = time.monotonic() + 120.0
    # Once the workers have their tasks (a worker that dies before is replaced, losing nothing).
    while not list(out.glob("*/poles.json")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    start = time.monotonic()
    os.kill(workers[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=60)
    assert time.monotonic() - start < 30.0
    assert proc.returncode == 1, (stdout, stderr)
    assert stderr.count("\n") == 1 and stderr.startswith(
        "drake-pfl: error: reproduce: a worker process died (killed by SIGKILL)"
    ), stderr
    assert "unfinished; the finished scenarios are kept: run the same command again" in stderr
    assert alive(workers, within=10.0) == []


@needs_proc
def test_a_killed_reproduce_takes_its_workers_with_it(tmp_path):
    proc, workers = start_reproduce(tmp_path / "out")
    proc.kill()
    proc.wait(timeout=10)
    assert alive(workers, within=10.0) == []


@pytest.mark.slow  # two quick reproduces of two scenarios: about 40 s
def test_workers_write_what_one_process_writes(tmp_path):
    """The same claims and runs (claims.json), poles and run summaries (wall times aside) on
    one process and on two workers."""
    names = ["planar_2dof", "case_a"]
    reproduce(tmp_path / "one", names, quick=True, jobs=1)
    reproduce(tmp_path / "two", names, quick=True, jobs=2)

    def without_times(path):
        data = json.loads(path.read_text())
        for run in data["runs"]:
            run.pop("wall_time_s")
        return data

    assert without_times(tmp_path / "one" / "claims.json") == without_times(tmp_path / "two" / "claims.json")
    for name in names:
        for file in ("poles.json", "pfl_c/summary.json"):
            one = json.loads((tmp_path / "one" / name / file).read_text())
            two = json.loads((tmp_path / "two" / name / file).read_text())
            for d in (one, two):
                d.pop("wall_time_s", None)
            assert one == two, (name, file)


def test_every_compiled_kernel_is_in_one_workers_share():
    """Each `compiled_*` getter of drake_pfl (its systems and its studies: the watch's test) is
    in exactly one chain of KERNEL_CHAINS (a new kernel left out would be compiled by every worker
    again), and each share of 1 to 4 workers covers every chain once; on two workers the longest
    chain and the sample kernel."""
    import ast
    from pathlib import Path

    import drake_pfl
    from drake_pfl.studies.workers import KERNEL_CHAIN_SECONDS, KERNEL_CHAINS, kernel_shares

    getters = set()
    for path in Path(drake_pfl.__file__).parent.rglob("*.py"):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and node.name.startswith("compiled_"):
                module = path.relative_to(Path(drake_pfl.__file__).parent).with_suffix("")
                getters.add((".".join(module.parts), node.name))
    listed = [getter for chain in KERNEL_CHAINS for getter in chain]
    assert sorted(listed) == sorted(getters)
    assert len(KERNEL_CHAIN_SECONDS) == len(KERNEL_CHAINS)
    for count in range(1, 5):
        shares = kernel_shares(count)
        assert len(shares) == count and sorted(c for share in shares for c in share) == list(range(len(KERNEL_CHAINS)))
    # On two workers the chain model's kernels, then the sample kernel, which links them and the
    # law's and the allocation's (on the other worker's share).
    assert kernel_shares(2)[0] == [0, len(KERNEL_CHAINS) - 1]


def test_a_workers_share_compiles_its_chains_in_order(monkeypatch):
    """compile_share calls its chains' getters in order; on two workers a kernel comes after the
    kernels it links on its own worker, and the Jacobian basis (which links four of the chain
    model's kernels) comes last on the other one; the controller's mass_bias right after what it
    links."""
    from drake_pfl.studies import simulate, workers
    from drake_pfl.systems import chain_model, pfl_controller, state_estimator, thrusters

    calls = []
    for module in (chain_model, pfl_controller, state_estimator, thrusters, simulate):
        for name in dir(module):
            if name.startswith("compiled_"):
                monkeypatch.setattr(module, name, lambda n=name: calls.append(n))
    shares = []
    for worker in range(2):
        calls.clear()
        workers.compile_share(worker, 2)
        shares.append(list(calls))
    links = {  # the kernels each one links (drake_pfl/systems/chain_model.py's getters)
        "compiled_chain_terms": ["compiled_actuation"],
        "compiled_mass_bias_kernel": ["compiled_chain_terms"],
        "compiled_model_kernel": ["compiled_chain_terms", "compiled_cholesky", "compiled_solve"],
        "compiled_predict_kernel": ["compiled_model_kernel"],
        "compiled_basis_kernel": ["compiled_chain_terms", "compiled_cholesky", "compiled_solve", "compiled_actuation"],
        "compiled_sample_kernel": ["compiled_mass_bias_kernel"],  # and the law's and allocation's (other worker)
    }
    assert sorted(shares[0] + shares[1]) == sorted(n for chain in workers.KERNEL_CHAINS for _, n in chain)
    for share in shares:
        for kernel, needed in links.items():
            if kernel in share:
                for other in needed:
                    assert other not in share or share.index(other) < share.index(kernel), (kernel, other)
    (basis_share,) = [share for share in shares if "compiled_basis_kernel" in share]
    assert basis_share[-1] == "compiled_basis_kernel" and "compiled_chain_terms" not in basis_share
    chain_share = shares[0] if "compiled_chain_terms" in shares[0] else shares[1]
    assert chain_share.index("compiled_mass_bias_kernel") <= chain_share.index("compiled_model_kernel")
    assert chain_share[-1] == "compiled_sample_kernel"
    other = shares[1] if chain_share is shares[0] else shares[0]
    assert {"compiled_kernel_3_2", "compiled_closed_form"} <= set(other)
    calls.clear()
    workers.compile_share(3, 2)  # a worker started again takes a share too
    assert calls == shares[1]
