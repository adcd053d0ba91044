"""`drake-pfl reproduce`: the orchestration. For each of the paper's scenarios: the poles of both
controllers, a run of each, the claims that `claims.CLAIMS_BY_SCENARIO` names for it; then
Table II, claims.json and the report.

The scenarios (and the crane study) run on `jobs` local worker processes (default: one per
core this process may use), each writing its own folder; the parent shows their progress, writes
each scenario's key.json as it finishes and assembles the report in the order of `names`, so
the files do not depend on `jobs`. With a Meshcat (a server in this process) everything runs
here, one after the other. A Ctrl-C stops the workers; finished scenarios stay cached.

A scenario whose inputs did not change since the last run into the same folder is not run
again: its key (over the scenario's dumped YAML, the package's version and source, and the
options) is stored with its claims, runs and Table II row in SCENARIO/key.json, written last;
`force=True` reruns all. `quick=True` shortens every run to QUICK_DURATION_S and leaves out the
claims (and Table II) that need the full run.
"""

import dataclasses
import hashlib
import json
import multiprocessing
import os
import queue as queue_module
import signal
import time
import warnings
from importlib import metadata
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed

from drake_pfl.checks import ConfigError
from drake_pfl.io import write_json, write_text
from drake_pfl.scenario import Scenario, load_scenario
from drake_pfl.studies.analysis import linearize, motor_lag_sweep, stability_margin_sweep
from drake_pfl.studies.crane import CRANE_SCENARIOS, crane_study
from drake_pfl.studies.outputs import check_run, write_run
from drake_pfl.studies.plotting import (
    plot_comparison,
    plot_eigenvalues,
    plot_motor_lag_sweep,
    plot_poles,
    plot_stability_margins,
    run_title,
)
from drake_pfl.studies.reproduce.claims import (
    CLAIMS,
    CLAIMS_BY_SCENARIO,
    LAG_SWEEP_TIME_CONSTANTS,
    MARGIN_FACTORS,
    TABLE_II_SCENARIOS,
    THRUSTER_CLAIMS_BY_SCENARIO,
    headline,
)
from drake_pfl.studies.reproduce.report import report_html, report_markdown
from drake_pfl.studies.reproduce.table_ii import (
    row_from_json,
    row_to_json,
    table_ii_html,
    table_ii_row_of,
    write_table_ii,
)
from drake_pfl.studies.workers import WorkerDied, bind_to_parent, compile_share, sigint_held
from drake_pfl.systems.pfl_controller import CONTROLLER_MODES

QUICK_DURATION_S = 10.0  # every run of `reproduce --quick` [s]
KEY_FILE = "key.json"
KEY_KIND = "drake-pfl reproduce scenario"


@dataclasses.dataclass
class ScenarioResults:
    """What a scenario's claims are computed from."""

    name: str
    scenario: Scenario
    linearizations: dict  # mode -> LinearizationResult
    results: dict  # mode -> SimulationResult
    margins: tuple | None = None  # (sweeps, largest) of the mismatch sweep
    lag_sweeps: dict | None = None  # gains -> (time constants, max Re, largest stable)

    @property
    def mechanism(self):
        return self.scenario.mechanism

    @property
    def equilibria(self) -> dict:
        return {mode: lin.x_eq for mode, lin in self.linearizations.items()}


class Progress:
    """A one-line progress bar per finished step, with the elapsed time."""

    def __init__(self, steps: int, start: float):
        self._steps, self._step, self._start = steps, 0, start

    def __call__(self, text: str) -> None:
        self._step += 1
        bar = "#" * round(30 * self._step / self._steps)
        print(f"[{bar:<30}] {self._step}/{self._steps} {text} ({time.perf_counter() - self._start:.1f} s)", flush=True)


def margin_sweep(out: Path, scenario: Scenario):
    """The stability-margin sweep of both controllers (margins.png)."""
    sweeps, largest = {}, {}
    for parameter in ("load_mass", "platform_inertia"):
        for mode in CONTROLLER_MODES:
            sweeps[parameter, mode], largest[parameter, mode] = stability_margin_sweep(
                scenario.with_controller_mode(mode), parameter=parameter, factors=MARGIN_FACTORS, tol=1e-5
            )
    plot_stability_margins(MARGIN_FACTORS, sweeps, out / "margins.png")
    return sweeps, largest


def lag_sweep(out: Path, scenario: Scenario) -> dict:
    """The motor-lag sweep of PFL-C with the simulation gains and with the experiment's gains
    (and compensation off) on the scenario's thrusters (motor_lag.png)."""
    experiment = load_scenario("experiment_known_load_thrusters").controller
    sweeps = {}
    for gains, controller in (("simulation", scenario.controller), ("experiment", experiment)):
        s = dataclasses.replace(scenario, controller=dataclasses.replace(controller, mode="pfl_c"))
        max_real, largest = motor_lag_sweep(s, LAG_SWEEP_TIME_CONSTANTS)
        sweeps[gains] = (LAG_SWEEP_TIME_CONSTANTS, max_real, largest)
    plot_motor_lag_sweep(sweeps, out / "motor_lag.png")
    return sweeps


def scenario_to_run(name: str, *, quick: bool = False) -> Scenario:
    """The shipped scenario `name`, shortened to QUICK_DURATION_S for a quick run."""
    base = load_scenario(name)
    return dataclasses.replace(base, duration=min(base.duration, QUICK_DURATION_S)) if quick else base


def run_scenario(
    out: Path, name: str, *, modes=CONTROLLER_MODES, meshcat=None, progress=print, quick: bool = False
) -> ScenarioResults:
    """Poles and runs of the controllers `modes` of one shipped scenario, with their files."""
    from drake_pfl.studies.simulate import simulate

    base = scenario_to_run(name, quick=quick)
    scenarios = {mode: base.with_controller_mode(mode) for mode in modes}
    lins = {mode: linearize(s) for mode, s in scenarios.items()}
    write_json(out / name / "poles.json", {m: lin.to_json() for m, lin in lins.items()})
    plot_poles(list(lins.values()), out / name / "poles.png", title=f"{name}: closed-loop poles")
    plot_eigenvalues(
        list(lins.values()), out / name / "eigenvalues.png", title=f"{name}: eigenvalues of the sampled loop"
    )
    progress(f"{name}: poles of both controllers")
    results = {}
    for mode, scenario in scenarios.items():
        recorder = meshcat if mode == "pfl_c" else None
        results[mode] = result = simulate(scenario=scenario, meshcat=recorder)
        result.name = run_title(name, mode)
        summary = write_run(result, out / name / mode, meshcat=recorder)
        progress(f"{name} [{mode}]: {summary['sim_time_s']:.1f} s simulated in {summary['wall_time_s']:.1f} s")
    if len(results) > 1:
        plot_comparison(results, out / name / "comparison.png", title=f"{name}: PFL-S vs PFL-C")
    return ScenarioResults(name, base, lins, results)


ALL_CLAIMS_BY_SCENARIO = {**CLAIMS_BY_SCENARIO, **THRUSTER_CLAIMS_BY_SCENARIO}
# Beyond the paper: the crane transport study (drake_pfl/studies/crane.py, docs/crane.md), its
# scenarios run together into OUT/crane/.
CRANE_STUDY = "crane"
REPRODUCE_NAMES = (*ALL_CLAIMS_BY_SCENARIO, CRANE_STUDY)


def _source_digest() -> str:
    """SHA-256 over the package's source and data files: a change to the code is a change of input."""
    import drake_pfl

    root = Path(drake_pfl.__file__).parent
    h = hashlib.sha256()
    for path in sorted(
        p
        for p in root.rglob("*")
        if p.is_file() and p.suffix in {".py", ".yaml", ".urdf", ".xml", ".sdf"} and "__pycache__" not in p.parts
    ):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _version() -> str:
    try:
        return metadata.version("drake-pfl")
    except metadata.PackageNotFoundError:
        return "unknown"


def scenario_key(name: str, scenario: Scenario, *, modes, quick: bool, recorded: bool, source: str) -> dict:
    """What a scenario's results depend on, and its digest (`key`)."""
    inputs = dict(
        scenario=name,
        scenario_yaml=yaml_dump_typed(scenario),
        version=_version(),
        source_sha256=source,
        options=dict(quick=bool(quick), meshcat=bool(recorded), modes=list(modes)),
    )
    return dict(key=hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest(), **inputs)


def cached(out: Path, name: str, key: dict, modes) -> dict | None:
    """The stored results of scenario `name` if its key.json has `key` and its run folders are
    whole (their manifests check), else None."""
    try:
        stored = json.loads((out / name / KEY_FILE).read_text())
    except (OSError, ValueError):
        return None
    if stored.get("kind") != KEY_KIND or stored.get("key") != key["key"]:
        return None
    try:
        for mode in modes:
            check_run(out / name / mode)
    except ConfigError:
        return None
    return stored


def default_jobs() -> int:
    """The number of cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def reproduce(
    out,
    names=REPRODUCE_NAMES,
    *,
    meshcat=None,
    quick: bool = False,
    force: bool = False,
    jobs: int | None = None,
) -> list[dict]:
    """Runs the shipped scenarios `names` into `out` (the paper's with both controllers, those on
    the real thrusters with PFL-C), checks their claims and writes claims.json, Table II, report.md
    and report.html; with a Meshcat, the PFL-C runs are also recorded (SCENARIO/pfl_c/meshcat.html).
    Scenarios whose inputs did not change are reused (see the module's docstring) unless `force`;
    `quick` shortens the runs and leaves out the claims that need the full run. `jobs`: local
    worker processes (default `default_jobs()`; 1 runs everything in this process, as does a
    Meshcat). The workers are spawned: they import the caller's main module, so a script that
    calls this with more than one job must do so under `if __name__ == "__main__":`."""
    out = Path(out)
    jobs = default_jobs() if jobs is None else jobs
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"jobs is {jobs!r}; allowed values: a whole number of at least 1")
    unknown = [n for n in names if n not in REPRODUCE_NAMES]
    if unknown:
        raise ValueError(f"no claims for scenario {unknown[0]!r}; allowed: {', '.join(REPRODUCE_NAMES)}")
    crane = CRANE_STUDY in names
    names = [n for n in names if n != CRANE_STUDY]
    start = time.perf_counter()
    modes_of = {n: CONTROLLER_MODES if n in CLAIMS_BY_SCENARIO else ("pfl_c",) for n in names}
    source = _source_digest()
    keys = {
        n: scenario_key(
            n,
            scenario_to_run(n, quick=quick),
            modes=modes_of[n],
            quick=quick,
            recorded=meshcat is not None,
            source=source,
        )
        for n in names
    }
    reuse = {} if force else {n: s for n in names if (s := cached(out, n, keys[n], modes_of[n])) is not None}
    steps = {n: 1 if n in reuse else len(modes_of[n]) + 1 + (n in TABLE_II_SCENARIOS and not quick) for n in names}
    progress = Progress(sum(steps.values()) + (len(CRANE_SCENARIOS) if crane else 0), start)
    for name in reuse:
        progress(f"{name}: unchanged, reused (--force reruns it)")
    tasks = [(name, (out, name, modes_of[name], quick)) for name in names if name not in reuse]
    if crane:
        tasks.append((CRANE_STUDY, (out, CRANE_STUDY, (), quick)))
    finished = dict(reuse)

    def store(name, stored):
        if name != CRANE_STUDY:
            write_json(out / name / KEY_FILE, dict(kind=KEY_KIND, **keys[name], **stored))  # last
        finished[name] = stored

    if meshcat is not None or jobs == 1 or len(tasks) < 2:
        for name, args in tasks:
            store(name, _task(*args, meshcat=meshcat, progress=progress))
    else:
        _run_on_workers(tasks, min(jobs, len(tasks)), progress, store)
    claims, runs, table_rows, dropped = [], [], [], []
    for name in names:
        stored = finished[name]
        kept = [c for c in stored["claims"] if not (quick and c.get("full_duration"))]
        dropped += [f"{c['scenario']}: {c['claim']}" for c in stored["claims"] if quick and c.get("full_duration")]
        claims += kept
        runs += stored["runs"]
        if stored.get("table_ii") is not None:
            table_rows.append(row_from_json(stored["table_ii"]))
    if table_rows:
        write_table_ii(out, table_rows)
    if crane:
        claims += finished[CRANE_STUDY]["claims"]
    write_json(
        out / "claims.json",
        {
            "claims": claims,
            "runs": runs,
            "quick": quick,
            "left_out": dropped,
            "reused": list(reuse),
            "headline": headline(claims),
        },
    )
    seconds = time.perf_counter() - start
    options = dict(quick=quick, dropped=dropped, skipped=list(reuse))
    write_text(out / "report.md", report_markdown(claims, runs, seconds, **options))
    write_text(
        out / "report.html",
        report_html(
            out,
            names,
            claims,
            runs,
            seconds,
            table_ii_html=table_ii_html(table_rows) if table_rows else None,
            **options,
        ),
    )
    print(
        f"{headline(claims)}"
        + (" (quick run)" if quick else "")
        + (f"; reused {len(reuse)} unchanged scenario(s)" if reuse else "")
        + f"; report: {out / 'report.md'} (total {seconds:.1f} s)"
    )
    return claims


def _run_and_judge(out: Path, name: str, modes, *, meshcat, progress, quick) -> dict:
    """Runs scenario `name` and returns its claims, runs and Table II row (JSON-ready)."""
    kinds = ALL_CLAIMS_BY_SCENARIO[name]
    section = "paper" if name in CLAIMS_BY_SCENARIO else "thrusters"
    ctx = run_scenario(out, name, modes=modes, meshcat=meshcat, progress=progress, quick=quick)
    if "margins" in kinds:
        ctx.margins = margin_sweep(out, ctx.scenario)
    if "lag_sweep" in kinds:
        ctx.lag_sweeps = lag_sweep(out, ctx.scenario)
    claims = [dict(c, section=section) for kind in kinds for c in CLAIMS[kind](ctx)]
    runs = []
    for mode, r in ctx.results.items():
        s = r.summary()
        runs.append(
            dict(
                scenario=name,
                controller=mode,
                **{k: s[k] for k in ("response_time_s", "peak_q", "max_abs_u", "outcome", "wall_time_s")},
            )
        )
    table = None
    if name in TABLE_II_SCENARIOS and not quick:  # Table II needs the full run
        # The PFL-C run was recorded with `meshcat`: its twin is recorded the same way.
        table = row_to_json(table_ii_row_of(name, ctx.results["pfl_c"].scenario, ctx.results["pfl_c"], meshcat=meshcat))
        progress(f"Table II: {name} done")
    return dict(claims=claims, runs=runs, table_ii=table)


# Local worker processes.

# Longest first, so that two workers finish together (measured wall times of a full run, s).
_TYPICAL_SECONDS = {
    "experiment_known_load_thrusters": 80,
    CRANE_STUDY: 75,
    "experiment_unknown_load_thrusters": 72,
    "experiment_known_load": 65,
    "experiment_unknown_load": 65,
    "uncertain": 65,
    "case_a_estimated": 55,
    "wind_heavy_load": 33,
}


def _task(out: Path, name: str, modes, quick: bool, *, meshcat=None, progress=print) -> dict:
    """One unit of a reproduce: a scenario's runs and claims, or the crane study (its claims)."""
    if name == CRANE_STUDY:
        return dict(claims=crane_study(out / CRANE_STUDY, progress=progress), runs=[], table_ii=None)
    return _run_and_judge(out, name, modes, meshcat=meshcat, progress=progress, quick=quick)


_progress_queue = None  # a worker's channel to the parent: ("line", text) and ("done", name)
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker_init(progress_queue, parent_pid: int, started, count: int) -> None:
    """A worker leaves Ctrl-C to the parent, ends with it, reports progress through the queue and
    compiles its share of the numba kernels (`compile_share`: the `started`-th of `count`
    workers), which every worker's tasks need."""
    global _progress_queue
    bind_to_parent(parent_pid)
    _progress_queue = progress_queue
    with started.get_lock():
        worker = started.value
        started.value += 1
    try:
        compile_share(worker, count)
    except Exception as e:  # a worker whose initializer raises would be started again and again
        warnings.warn(f"reproduce: a worker could not compile its share of the kernels ({e})", stacklevel=1)


def _worker_task(*args) -> dict:
    """_task on a worker; its progress lines, then a "done" marker, go through the queue, so that
    the parent has every line of a task before it stores the task's result."""
    try:
        return _task(*args, progress=lambda text: _progress_queue.put(("line", text)))
    finally:
        _progress_queue.put(("done", args[1]))


def _run_on_workers(tasks, jobs: int, progress, store) -> None:
    """Runs `tasks` [(name, args of _task)] on `jobs` spawned worker processes, longest first,
    relaying their progress lines, and `store(name, result)` as each finishes (after its last
    line). A worker's error is raised here once every other finished task is stored (the
    workers still running are stopped); so is a worker process that dies (WorkerDied: no pool
    would ever finish its task) and a Ctrl-C. Each worker first compiles its share of the numba
    kernels (`compile_share`): every task's 30 s runs take them up at their first sample."""
    order = sorted(tasks, key=lambda task: -_TYPICAL_SECONDS.get(task[0], 20))
    context = multiprocessing.get_context("spawn")
    # One BLAS thread per worker (the workers are the parallelism), unless the user set them.
    unset = [k for k in BLAS_THREAD_VARIABLES if k not in os.environ]
    os.environ.update({k: "1" for k in unset})
    try:
        with sigint_held() as caught:  # the workers (and the queue's helper) are born with SIGINT ignored
            progress_queue = context.Queue()
            started = context.Value("i", 0)
            args = (progress_queue, os.getpid(), started, jobs)
            pool = context.Pool(jobs, initializer=_worker_init, initargs=args)
            workers = [p for p in multiprocessing.active_children() if p.name.startswith("SpawnPoolWorker")]
    finally:
        for k in unset:
            os.environ.pop(k, None)
    if caught:
        pool.terminate()
        raise KeyboardInterrupt
    try:
        pending = {name: pool.apply_async(_worker_task, args) for name, args in order}
        done = set()

        def relay(timeout):
            try:
                item = progress_queue.get(timeout=timeout)
                while True:
                    kind, payload = item
                    if kind == "line":
                        progress(payload)
                    else:
                        done.add(payload)
                    item = progress_queue.get_nowait()
            except queue_module.Empty:
                pass

        while pending:
            relay(0.2)
            failed = None
            for name in [n for n, result in pending.items() if result.ready() and n in done]:
                result = pending.pop(name)
                if result.successful():
                    store(name, result.get())
                elif failed is None:
                    failed = result
            if failed is not None:
                failed.get()  # raises the worker's exception, the finished tasks stored
            dead = [p for p in workers if p.exitcode is not None]
            if dead:
                relay(0.2)
                for name in [n for n, result in pending.items() if result.ready() and n in done]:
                    result = pending.pop(name)
                    if result.successful():
                        store(name, result.get())
                code = dead[0].exitcode
                how = f"exit code {code}"
                if code < 0 and -code in signal.valid_signals():
                    how = f"killed by {signal.Signals(-code).name}"
                raise WorkerDied(
                    f"reproduce: a worker process died ({how}), {', '.join(pending)} unfinished; the finished "
                    "scenarios are kept: run the same command again to redo the others"
                )
        pool.close()
        pool.join()
    finally:
        pool.terminate()
