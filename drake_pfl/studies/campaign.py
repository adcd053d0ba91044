"""Monte Carlo robustness campaigns: perturbed runs of a base scenario, on local worker
processes or on a Dask cluster.

A campaign file (typed, `yaml_load_typed`) names a base scenario, the number of runs, a
seed and the distributions of the perturbations; every field is checked before the first
run. Run i draws its perturbations from numpy's generator seeded with (seed, i), so any
run can be redone alone and the results do not depend on the order or place the runs
were done. A run that raises or diverges, or whose worker process dies, is a row with
`success` false and its reason.

The output folder holds one campaign:
- `campaign.lock`: locked (flock) by the one campaign writing to the folder; a second one
  is refused at once.
- `campaign.yaml` and `campaign_base.yaml`: the campaign and its base scenario as run,
  written before the first run; `drake-pfl campaign OUT/campaign.yaml --out OUT` resumes
  from them. A resume whose campaign or base scenario differs is refused (only `runs` and
  `worst_cases` may change: each run depends on (seed, i) alone).
- `results.csv`: one line per finished run, written whole and fsynced. On resume a torn
  or unparsable last line (a full disk, a kill) is cut off and its run redone; finished
  lines are kept as they are.
At the end: the success rate, histograms of the figures, and the worst runs written back
as scenario files that replay exactly (`worst/run_N.yaml`).

Ctrl-C (SIGINT) stops the workers at once and keeps every finished row; workers die with
their parent, however it ends.
"""

import contextlib
import csv
import dataclasses
import hashlib
import io
import math
import multiprocessing
import multiprocessing.connection
import multiprocessing.resource_tracker
import os
import signal
import time
from collections import deque
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from drake_pfl.checks import Checker, ConfigError, load_config
from drake_pfl.io import write_text
from drake_pfl.scenario import MAX_SEED, Scenario, load_scenario, validate_scenario
from drake_pfl.studies.workers import bind_to_parent, sigint_held
from drake_pfl.systems.wind import WindWindow

# The parameters each distribution takes (all of them required, no others allowed).
PARAMETERS = {
    "fixed": ("value",),
    "uniform": ("low", "high"),  # low <= high; equal bounds give that value
    "normal": ("mean", "std"),  # std >= 0
    "log_uniform": ("low", "high"),  # 0 < low <= high
}
DISTRIBUTIONS = tuple(PARAMETERS)
MAX_RUNS = 100_000
MAX_WORKERS = 256

RESULTS = "results.csv"
LOCK = "campaign.lock"
CAMPAIGN_RECORD = "campaign.yaml"
BASE_RECORD = "campaign_base.yaml"


class CampaignError(ConfigError):
    """A campaign that cannot start or go on (another one holds the folder, the folder holds
    a different campaign, results.csv cannot be read or written, the Dask scheduler cannot
    be reached): one line, with the way out."""


@dataclasses.dataclass(kw_only=True)
class Distribution:
    distribution: str = "fixed"  # fixed | uniform | normal | log_uniform
    value: float | None = None  # fixed
    low: float | None = None  # uniform, log_uniform
    high: float | None = None
    mean: float | None = None  # normal
    std: float | None = None

    def check(self, c: Checker, *, low: float | None = None, low_open: bool = False, unit: str = "") -> None:
        """`low` (open with `low_open`): the bound of the quantity drawn (a mass > 0), which
        a fixed value and the lower bound of a uniform or log-uniform distribution must
        respect, and the mean of a normal one (a normal draw beyond it is a failed run)."""
        c.choice("distribution", self.distribution, DISTRIBUTIONS)
        needed = PARAMETERS[self.distribution]
        for name in ("value", "low", "high", "mean", "std"):
            v = getattr(self, name)
            if name in needed:
                c.require(name, v is not None, f"is required by a {self.distribution} distribution")
                c.number(name, v)
            else:
                c.require(
                    name,
                    v is None,
                    f"is not a parameter of a {self.distribution} distribution (it takes {', '.join(needed)})",
                )
        if self.distribution in ("uniform", "log_uniform"):
            if self.distribution == "log_uniform":
                c.positive("low", self.low)
            c.require("high", self.high >= self.low, f"must be at least low ({self.low:g}), got {self.high:g}")
        if self.distribution == "normal":
            c.nonnegative("std", self.std)
        if low is not None:
            name = {"fixed": "value", "normal": "mean"}.get(self.distribution, "low")
            c.number(name, getattr(self, name), low=low, low_open=low_open, unit=unit)

    def sample(self, rng) -> float:
        if self.distribution == "fixed":
            return float(self.value)
        if self.distribution == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.distribution == "normal":
            return float(rng.normal(self.mean, self.std))
        return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))


# Perturbed quantity -> (its lower bound, open); unlisted: any finite number.
_DOMAINS = {
    "load_mass": (0.0, True),
    "platform_mass": (0.0, True),
    "platform_inertia_scale": (0.0, True),
    "wind_speed": (0.0, False),
}
_PERTURBED = ("load_mass", "platform_mass", "platform_inertia_scale", "wind_speed", "wind_direction_deg")


@dataclasses.dataclass(kw_only=True)
class Perturbations:
    """Unset: not perturbed. Masses and scales multiply nothing: they are the values."""

    load_mass: Distribution | None = None  # [kg]
    platform_mass: Distribution | None = None  # [kg]
    platform_inertia_scale: Distribution | None = None  # x the nominal inertia
    wind_speed: Distribution | None = None  # [m/s], blowing over the whole run ...
    wind_direction_deg: Distribution | None = None  # ... towards this direction from x
    initial_q_std: float = 0.0  # [rad], Gaussian added to every initial joint angle
    noise_seed: bool = True  # a new random_seed (sensor noise, turbulence) per run

    def check(self, c: Checker) -> None:
        for name in _PERTURBED:
            d = getattr(self, name)
            if d is not None:
                low, low_open = _DOMAINS.get(name, (None, False))
                d.check(c.at(name), low=low, low_open=low_open)
        c.require(
            "wind_direction_deg",
            self.wind_direction_deg is None or self.wind_speed is not None,
            "needs wind_speed (a direction alone blows nothing)",
        )
        c.nonnegative("initial_q_std", self.initial_q_std, high=math.pi, unit=" rad")


@dataclasses.dataclass(kw_only=True)
class CampaignConfig:
    base: str = ""  # the base scenario file, relative to the campaign file
    runs: int = 10
    seed: int = 0
    duration: float | None = None  # overrides the base scenario's
    perturbations: Perturbations = dataclasses.field(default_factory=Perturbations)
    # A run succeeds if it does not diverge and max |q| over its last second is below:
    max_final_abs_q: float = 0.01  # [rad]
    worst_cases: int = 3

    def check(self, c: Checker) -> None:
        c.require("base", bool(self.base), "is required (the base scenario file, relative to the campaign file)")
        c.integer("runs", self.runs, low=1, high=MAX_RUNS)
        c.integer("seed", self.seed, low=0, high=MAX_SEED)
        if self.duration is not None:
            c.positive("duration", self.duration, unit=" s")
        self.perturbations.check(c.at("perturbations"))
        c.positive("max_final_abs_q", self.max_final_abs_q, unit=" rad")
        c.integer("worst_cases", self.worst_cases, low=0, high=MAX_RUNS)


FIELDS = [
    "run",
    "random_seed",
    "load_mass",
    "platform_mass",
    "platform_inertia_scale",
    "wind_speed",
    "wind_direction_deg",
    "success",
    "diverged",
    "reason",
    "final_abs_q",
    "max_abs_u",
    "response_time_q4_s",
    "response_time_q5_s",
    "wall_time_s",
]
_INT_FIELDS = ("run", "random_seed")
_BOOL_FIELDS = ("success", "diverged")


def load_campaign(path, *, runs: int | None = None) -> tuple[CampaignConfig, Scenario]:
    """The campaign file `path` (with `runs` overriding its run count) and its base
    scenario (with the campaign's duration), every field checked: ConfigError in one line."""
    path = Path(path)
    config = load_config(path, CampaignConfig, what="campaign")
    if runs is not None:
        config.runs = runs
    config.check(Checker(str(path)))
    base_path = path.parent / config.base
    base = load_scenario(base_path)
    if config.duration is not None:
        base.duration = config.duration
        validate_scenario(base, source=f"{path} (base {base_path} with its duration)")
    return config, base


def _draw(config: CampaignConfig, run: int):
    """Run `run`'s generator and the perturbed values drawn first from it."""
    rng = np.random.default_rng([config.seed, run])
    p = config.perturbations
    return rng, {name: None if getattr(p, name) is None else getattr(p, name).sample(rng) for name in _PERTURBED}


def sample_run(config: CampaignConfig, base: Scenario, run: int) -> tuple[Scenario, dict]:
    """Run `run`'s scenario and the values drawn for it (a function of seed and run only)."""
    rng, values = _draw(config, run)
    p = config.perturbations
    s = dataclasses.replace(base)
    plant = dataclasses.replace(base.plant)
    if values["load_mass"] is not None:
        plant.load_mass = values["load_mass"]
    if values["platform_mass"] is not None:
        plant.platform_mass = values["platform_mass"]
    if values["platform_inertia_scale"] is not None:
        from drake_pfl.model import PLATFORM_BODY, get_mechanism, make_plant

        body = make_plant(get_mechanism(base.model)).GetBodyByName(PLATFORM_BODY)
        nominal = np.diag(body.default_rotational_inertia().CopyToFullMatrix3())
        plant.platform_inertia = (nominal * values["platform_inertia_scale"]).tolist()
    s.plant = plant
    if values["wind_speed"] is not None:
        direction = math.radians(values["wind_direction_deg"] or 0.0)
        v = values["wind_speed"] * np.array([math.cos(direction), math.sin(direction), 0.0])
        window = WindWindow(start=0.0, end=s.duration + 1.0, velocity=v.tolist())
        s.wind = dataclasses.replace(base.wind, windows=[window])
    if p.initial_q_std > 0:
        q = base.q0() + rng.normal(0, p.initial_q_std, base.num_joints)
        s.initial_state = dataclasses.replace(base.initial_state, q=q.tolist())
    s.random_seed = int(rng.integers(0, 2**31 - 1)) if p.noise_seed else base.random_seed
    validate_scenario(s, source=f"campaign run {run}")
    return s, values


def _failed_row(run: int, reason: str) -> dict:
    return {"run": run, "success": False, "diverged": False, "reason": reason}


def execute_run(config_yaml: str, base_yaml: str, run: int) -> dict:
    """One run's row of results.csv (never raises). The campaign and its base scenario
    come as YAML text, so that a worker anywhere (a process, a Dask worker on another
    machine) needs nothing else."""
    from drake_pfl.studies.simulate import simulate

    start = time.perf_counter()
    row = {"run": run}
    try:
        config = yaml_load_typed(schema=CampaignConfig, data=config_yaml)
        base = yaml_load_typed(schema=Scenario, data=base_yaml)
        row.update(_draw(config, run)[1])  # recorded even if the scenario drawn is unusable
        scenario, _ = sample_run(config, base, run)
        row["random_seed"] = scenario.random_seed
        r = simulate(scenario=scenario)
        last = r.t >= r.t[-1] - 1.0
        final = float(np.abs(r.q[last]).max())
        summary = r.summary()
        rt = summary["response_time_s"]
        row.update(
            diverged=r.diverged,
            reason=r.reason,
            final_abs_q=final,
            max_abs_u=float(np.nanmax(np.abs(r.u))) if np.isfinite(r.u).any() else None,
            response_time_q4_s=rt[3] if len(rt) > 4 else None,
            response_time_q5_s=rt[4] if len(rt) > 4 else None,
            success=bool(not r.diverged and final < config.max_final_abs_q),
        )
        if not row["success"] and not r.diverged:
            row["reason"] = f"max |q| over the last second {final:.3g} rad >= max_final_abs_q {config.max_final_abs_q}"
    except Exception as e:  # a failed run is a result, not the end of the campaign
        row.update(_failed_row(run, f"{type(e).__name__}: {e}"))
    row["wall_time_s"] = time.perf_counter() - start
    return row


# results.csv: one row a line, each line written whole (one write) and fsynced.


def _format_row(row: dict) -> str:
    def text(k):
        v = row.get(k)
        return "" if v is None else " ".join(str(v).split()) if k == "reason" else str(v)

    f = io.StringIO()
    csv.writer(f, lineterminator="\n").writerow([text(k) for k in FIELDS])
    return f.getvalue()


_HEADER = ",".join(FIELDS) + "\n"


def _parse_row(values: list[str]) -> dict:
    """One line's row, or ValueError saying what is wrong with it."""
    if len(values) != len(FIELDS):
        raise ValueError(f"it has {len(values)} fields, not {len(FIELDS)}")
    row = {}
    for k, v in zip(FIELDS, values):
        if k in _BOOL_FIELDS:
            if v not in ("True", "False"):
                raise ValueError(f"its {k} is {v!r}, not True or False")
            row[k] = v == "True"
        elif k == "reason":
            row[k] = v
        elif k in _INT_FIELDS:
            row[k] = int(v) if v else None
        else:
            row[k] = float(v) if v else None
    if row["run"] is None or row["run"] < 0:
        raise ValueError("it has no run number")
    return row


def _scan(results_csv: Path) -> tuple[list[dict], int, str]:
    """The rows of results.csv, the length in bytes of its sound part and what lies beyond
    (a torn or unparsable last line: '' if none). Anything else wrong is a CampaignError."""
    data = results_csv.read_bytes() if results_csv.exists() else b""
    end = data.rfind(b"\n") + 1  # every line written ends in a newline: beyond it, a torn one
    beyond = f"a torn last line ({len(data) - end} bytes without a newline)" if end < len(data) else ""
    lines = data[:end].split(b"\n")[:-1]
    if not lines:
        return [], 0, beyond
    if lines[0].decode("utf-8", "replace") + "\n" != _HEADER:
        raise CampaignError(
            f"{results_csv}: its first line is not the header of a campaign's results; use another --out "
            "or delete that folder"
        )
    rows, seen, offsets, offset = [], set(), [], len(lines[0]) + 1
    for number, line in enumerate(lines[1:], start=2):
        offsets.append(offset)
        offset += len(line) + 1
        try:
            (values,) = csv.reader([line.decode("utf-8")])
            row = _parse_row(values)
        except (ValueError, UnicodeDecodeError) as e:
            if number == len(lines):  # the last line: cut off, its run redone
                return rows, offsets[-1], " and ".join(filter(None, (f"an unparsable last line ({e})", beyond)))
            raise CampaignError(
                f"{results_csv}: line {number} is not a result row ({e}); delete that line to redo its run, "
                "or use another --out"
            ) from None
        if row["run"] in seen:
            raise CampaignError(
                f"{results_csv}: line {number} repeats run {row['run']}; delete one of them, or use another --out"
            )
        rows.append(row)
        seen.add(row["run"])
    return rows, end, beyond


def _append(results_csv: Path, row: dict) -> None:
    """One whole line per finished run (the header with the first), fsynced; on a failed
    write (a full disk) the file is cut back to its last whole line."""
    fd = os.open(results_csv, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        size = os.fstat(fd).st_size
        data = memoryview(((_HEADER if size == 0 else "") + _format_row(row)).encode())
        try:
            while data:
                data = data[os.write(fd, data) :]
            os.fsync(fd)
        except OSError as e:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, size)
            raise CampaignError(
                f"cannot append run {row['run']} to {results_csv} ({e.strerror or e}); the finished rows are "
                "kept: make room and run the campaign again to resume"
            ) from None
    finally:
        os.close(fd)


def read_results(results_csv: Path) -> list[dict]:
    """The finished rows of a results.csv, by run (a torn or unparsable last line left out)."""
    rows, _, _ = _scan(Path(results_csv))
    return sorted(rows, key=lambda r: r["run"])


# The output folder: one writer, one campaign.


@contextlib.contextmanager
def _folder_lock(out: Path):
    """Holds an exclusive flock on out/campaign.lock, or refuses at once."""
    import fcntl

    path = out / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as e:
        raise CampaignError(f"cannot open {path} ({e.strerror or e}); use another --out") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
            raise CampaignError(
                f"another campaign (process {holder or '?'}) is writing to {out}; wait for it to end, "
                "or use another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def _identity(config: CampaignConfig, base_text: str) -> str:
    """What a row depends on: the campaign but for its base's name, run count and summary
    size, and the base scenario as run."""
    same = dataclasses.replace(config, base=BASE_RECORD, runs=1, worst_cases=0)
    return hashlib.sha256((yaml_dump_typed(same) + "\0" + base_text).encode()).hexdigest()


_IDENTITY_LINE = "# identity: "


def _claim_folder(out: Path, path: Path, config: CampaignConfig, base_text: str) -> None:
    """Records the campaign in `out`, or refuses if `out` holds another campaign's results."""
    record, base_record = out / CAMPAIGN_RECORD, out / BASE_RECORD
    identity = _identity(config, base_text)
    if record.exists():
        lines = record.read_text(errors="replace").splitlines()
        recorded = next((ln[len(_IDENTITY_LINE) :] for ln in lines if ln.startswith(_IDENTITY_LINE)), None)
        if recorded is None and record.resolve() == path.resolve():
            raise CampaignError(
                f"{path} is a campaign file in the output folder itself, where the campaign as run is recorded; "
                "use another --out"
            )
        if recorded != identity:
            raise CampaignError(
                f"{out} holds the results of a different campaign (its {CAMPAIGN_RECORD} differs from {path} and its "
                f"base scenario in more than runs and worst_cases); use another --out, or delete {out}"
            )
    elif (out / RESULTS).exists():
        raise CampaignError(
            f"{out} has a {RESULTS} but no {CAMPAIGN_RECORD} to tell which campaign made it; use another --out, "
            f"or delete {out}"
        )
    sources = {path.resolve(), (path.parent / config.base).resolve()}
    text = (
        f"# The campaign of {RESULTS} in this folder, as run by drake-pfl campaign; its base scenario\n"
        f"# (with the campaign's duration) is {BASE_RECORD}. Do not edit: a resume checks this line:\n"
        f"{_IDENTITY_LINE}{identity}\n" + yaml_dump_typed(dataclasses.replace(config, base=BASE_RECORD))
    )
    for target, content in ((base_record, base_text), (record, text)):  # the record last: it vouches for both
        if target.resolve() not in sources:  # resuming from the record itself
            write_text(target, content)


# Local workers: spawned processes, each fed one run at a time through its own pipe.


def _worker_main(texts: tuple[str, str], conn, parent_pid: int) -> None:
    bind_to_parent(parent_pid)
    while True:
        try:
            run = conn.recv()
        except (EOFError, OSError):
            return
        if run is None:
            return
        conn.send(execute_run(*texts, run))


def _exit_text(code) -> str:
    if code is None:
        return "still running"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"killed by {signal.Signals(-code).name}"
    return f"exit code {code}"


class _Worker:
    def __init__(self, context, texts):
        self.conn, child_conn = context.Pipe()
        self.process = context.Process(
            target=_worker_main, args=(texts, child_conn, os.getpid()), name="drake-pfl campaign worker", daemon=True
        )
        try:
            with sigint_held() as caught:  # born with SIGINT ignored; a Ctrl-C meanwhile is held
                self.process.start()
        finally:
            child_conn.close()
        self.run = None
        if caught:
            self.stop()
            self.reap()
            raise KeyboardInterrupt

    def give(self, run) -> None:
        self.run = run
        with contextlib.suppress(OSError):  # a dead worker: its sentinel tells
            self.conn.send(run)

    def stop(self) -> None:
        if self.process.is_alive():
            self.process.terminate()

    def reap(self) -> None:
        self.process.join(2.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(2.0)
        self.conn.close()


def _run_local(texts, todo, workers: int, record) -> None:
    context = multiprocessing.get_context("spawn")  # no fork of a process holding Drake threads
    # Started now, not inside a worker's start, which it would leave with SIGINT unblocked.
    multiprocessing.resource_tracker.ensure_running()
    pending = deque(todo)
    pool = []
    try:
        for _ in range(min(workers, len(pending))):
            pool.append(_Worker(context, texts))
        for w in pool:
            w.give(pending.popleft())
        while busy := [w for w in pool if w.run is not None]:
            ready = set(multiprocessing.connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
            for w in busy:
                if w.conn not in ready and w.process.sentinel not in ready:
                    continue
                row = None
                with contextlib.suppress(EOFError, OSError):
                    if w.conn.poll():
                        row = w.conn.recv()
                if row is not None:
                    record(row)
                    w.give(pending.popleft() if pending else None)
                    continue
                w.process.join(2.0)
                died = _exit_text(w.process.exitcode)
                record(_failed_row(w.run, f"the worker process died during this run ({died})"))
                pool.remove(w)
                w.reap()
                if pending:
                    pool.append(_Worker(context, texts))
                    pool[-1].give(pending.popleft())
    finally:
        for w in pool:
            w.stop()
        for w in pool:
            w.reap()


def _run_dask(scheduler, texts, todo, record, connect_timeout: float) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise CampaignError("a Dask scheduler needs dask.distributed: pip install 'drake-pfl[dask]'") from None
    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, timeout=connect_timeout)
        except Exception as e:  # OSError, TimeoutError, ValueError (a bad address), ...
            raise CampaignError(
                f"cannot connect to the Dask scheduler {scheduler!r} within {connect_timeout:g} s "
                f"({type(e).__name__}: {' '.join(str(e).split())[:200]}); check the address (tcp://host:port) "
                "and that the scheduler runs"
            ) from None
    else:
        client = scheduler
    futures = {}
    try:
        if todo:  # a scheduler without workers would wait for ever: refuse after the timeout
            try:
                client.wait_for_workers(1, timeout=connect_timeout)
            except Exception:
                raise CampaignError(
                    f"the Dask scheduler {scheduler if own else 'given'} has no workers (none joined within "
                    f"{connect_timeout:g} s); start one: dask worker ADDRESS (see the README)"
                ) from None
        futures = {client.submit(execute_run, *texts, i, pure=False): i for i in todo}
        for future in as_completed(futures):
            try:
                row = future.result()
            except Exception as e:  # e.g. KilledWorker: a worker died during the run
                row = _failed_row(futures[future], f"the Dask task failed: {type(e).__name__}: {e}")
            record(row)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(futures))
        raise
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close(timeout=5)


def _print(message: str) -> None:
    print(message, flush=True)


def run_campaign(
    path, out, *, workers=2, scheduler=None, limit=None, runs=None, progress=_print, connect_timeout=10.0
) -> list[dict]:
    """Runs the campaign file `path` into `out` (results.csv, summary, histograms, worst
    cases): on `workers` local processes, or on the Dask scheduler at `scheduler` (an
    address, reached within `connect_timeout` seconds, or a dask.distributed Client).
    `runs` overrides the file's run count; `limit` stops after that many new runs.
    Started again on the same `out` it resumes. Bad input and refusals: ConfigError (a
    CampaignError for the folder, results.csv and the scheduler), one line each. Ctrl-C:
    KeyboardInterrupt after the workers have stopped, every finished row kept."""
    path = Path(path)
    config, base = load_campaign(path, runs=runs)
    if not (isinstance(workers, int) and not isinstance(workers, bool) and 1 <= workers <= MAX_WORKERS):
        raise CampaignError(f"workers must be an integer from 1 to {MAX_WORKERS}, got {workers!r}")
    if limit is not None and not (isinstance(limit, int) and limit >= 0):
        raise CampaignError(f"limit must be an integer of at least 0, got {limit!r}")
    texts = (yaml_dump_typed(config), yaml_dump_typed(base))
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CampaignError(f"cannot make the output folder {out} ({e.strerror or e})") from None
    try:
        with _folder_lock(out):
            return _run_in(out, path, config, base, texts, workers, scheduler, limit, progress, connect_timeout)
    except OSError as e:  # a full disk, a folder made read-only, no more processes, ...
        where = f" ({e.filename})" if e.filename else ""
        raise CampaignError(
            f"the campaign in {out} stopped: {e.strerror or e}{where}; the finished rows are kept: run it again "
            "to resume"
        ) from None


def _run_in(out, path, config, base, texts, workers, scheduler, limit, progress, connect_timeout) -> list[dict]:
    """run_campaign in the locked folder `out`."""
    results_csv = out / RESULTS
    _claim_folder(out, path, config, texts[1])
    rows, keep, dropped = _scan(results_csv)
    if dropped:
        os.truncate(results_csv, keep)
        progress(f"campaign: cut {dropped} off {results_csv}; that run is redone")
    finished = {r["run"] for r in rows}
    todo = [i for i in range(config.runs) if i not in finished]
    if limit is not None:
        todo = todo[:limit]
    done, total, start = sum(r["run"] < config.runs for r in rows), config.runs, time.perf_counter()
    progress(f"campaign: {len(todo)} runs to do, {done} already in {results_csv}")

    def record(row):
        nonlocal done
        _append(results_csv, row)
        done += 1
        status = "ok" if row["success"] else f"FAILED ({row.get('reason', '')[:80]})"
        bar = "#" * round(30 * done / total)
        progress(f"[{bar:<30}] {done}/{total} run {row['run']}: {status} ({time.perf_counter() - start:.1f} s)")

    try:
        if todo and scheduler is not None:
            _run_dask(scheduler, texts, todo, record, connect_timeout)
        elif todo:
            _run_local(texts, todo, workers, record)
    except KeyboardInterrupt:
        # Counted from the file: a Ctrl-C between a row's write and its count must not miscount.
        done = sum(r["run"] < config.runs for r in read_results(results_csv))
        progress(f"campaign: interrupted; {done} of {total} runs are in {results_csv}: run it again to resume")
        raise
    rows = [r for r in read_results(results_csv) if r["run"] < config.runs]
    summarize(out, config, base, rows)
    return rows


def summarize(out: Path, config: CampaignConfig, base: Scenario, rows: list[dict]) -> None:
    """summary.md, histograms.png and the worst runs as replayable scenario files."""
    from drake_pfl.studies.plotting import plot_campaign_histograms

    n = len(rows)
    ok = sum(r["success"] for r in rows)

    def badness(r):
        return not r["success"], r["diverged"], math.inf if r["final_abs_q"] is None else r["final_abs_q"]

    worst = sorted(rows, key=badness, reverse=True)[: config.worst_cases]
    (out / "worst").mkdir(exist_ok=True)
    for old in (out / "worst").glob("run_*.yaml"):  # from an earlier, partial summary
        old.unlink()
    replay = {}
    for r in worst:
        try:
            scenario, _ = sample_run(config, base, r["run"])
        except Exception as e:  # e.g. a draw outside the quantity's domain: nothing to replay
            replay[r["run"]] = f"none ({' '.join(str(e).split())})"
            continue
        write_text(out / "worst" / f"run_{r['run']}.yaml", yaml_dump_typed(scenario))
        replay[r["run"]] = f"worst/run_{r['run']}.yaml"
    lines = [
        f"# Campaign: {n} runs of {config.runs}, {ok} succeeded ({100 * ok / max(n, 1):.0f} %)",
        "",
        f"Success: not diverged and max |q| over the last second < {config.max_final_abs_q} rad.",
        "",
        "| worst run | success | final max abs q [rad] | reason | replay |",
        "|---|---|---|---|---|",
    ]
    for r in worst:
        reason = (r["reason"] or "").replace("|", "/")
        lines.append(f"| {r['run']} | {r['success']} | {r['final_abs_q']} | {reason} | {replay[r['run']]} |")
    write_text(out / "summary.md", "\n".join(lines) + "\n")
    plot_campaign_histograms(rows, out / "histograms.png")
