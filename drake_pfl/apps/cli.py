"""drake-pfl: simulate, linearize and reproduce the paper's PFL control of a
cable-suspended multirotor platform with an attached load."""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_pfl.checks import Checker, ConfigError
from drake_pfl.scenario import MAX_DURATION_S, load_scenario, resolve_scenario_path, shipped_scenarios
from drake_pfl.studies.analysis import AnalysisError
from drake_pfl.studies.workers import WorkerDied
from drake_pfl.systems.pfl_controller import CONTROLLER_MODES, ControllerError

# Default output folders: the main job's, and the one every other command writes under.
RESULTS_DIR = Path("results")
RUNS_DIR = Path("runs")


class CliError(Exception):
    """A one-line reason for a non-zero exit."""


def start_meshcat():
    """Drake's Meshcat server, listening on loopback only."""
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    print(f"Meshcat listening at {meshcat.web_url()}", flush=True)
    return meshcat


def wait_for_interrupt(message: str) -> None:
    """Keeps the process (and its servers) alive until Ctrl-C or SIGTERM."""
    import signal
    import time

    print(message, flush=True)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("stopped", flush=True)


def check_option(name: str, value, **rule) -> None:
    """A command-line value checked like a file field (one line naming the option)."""
    kind = rule.pop("kind", "positive")
    getattr(Checker("command line"), kind)(name, value, **rule)


def cmd_simulate(args) -> int:
    from drake_pfl.studies.outputs import prepare_output_dir, write_run
    from drake_pfl.studies.plotting import run_title
    from drake_pfl.studies.simulate import simulate

    scenario = load_scenario(args.scenario, controller=args.controller)
    if args.duration is not None:
        check_option("--duration", args.duration, high=MAX_DURATION_S, unit=" s")
        scenario.duration = args.duration
    name = resolve_scenario_path(args.scenario).stem
    out = Path(args.out) if args.out else RUNS_DIR / name / scenario.controller.mode
    prepare_output_dir(out, what="--out" if args.out else "output folder")  # before the run, not after
    meshcat = start_meshcat() if args.meshcat else None
    result = simulate(scenario=scenario, meshcat=meshcat)
    result.name = run_title(name, scenario.controller.mode)
    summary = write_run(result, out, meshcat=meshcat)
    print(
        f"{name} [{scenario.controller.mode}]: {summary['sim_time_s']:.2f} s "
        f"simulated in {summary['wall_time_s']:.2f} s; final |q| max "
        f"{np.abs(result.q[-1]).max():.3g} rad; wrote {out}/"
    )
    if meshcat is not None:
        print(f"replayable recording: {out / 'meshcat.html'}")
        if args.wait:
            wait_for_interrupt(f"Meshcat keeps serving the recording at {meshcat.web_url()}; press Ctrl-C to quit")
    if not result.completed:
        raise CliError(f"simulation {result.outcome.replace('_', ' ')}: {result.reason}")
    return 0


def cmd_linearize(args) -> int:
    from drake_pfl.studies.analysis import linearize

    scenario = load_scenario(args.scenario, controller=args.controller)
    if args.plot:
        from drake_pfl.studies.outputs import prepare_output_dir

        prepare_output_dir(Path(args.plot).parent, what="--plot", replace=False)
    result = linearize(scenario)
    data = result.to_json()
    if args.json:
        from drake_pfl.io import json_safe

        print(json.dumps(json_safe(data), indent=2, allow_nan=False))
    else:
        print(f"{resolve_scenario_path(args.scenario).stem} [{result.controller}] at x* = {np.round(result.x_eq, 6)}")
        print(f"  continuous poles (max Re = {data['continuous']['max_real']:.6g}):")
        for z in result.poles:
            print(f"    {z.real:+12.6f} {z.imag:+12.6f}j")
        print(f"  discrete eigenvalues at {1 / result.period:g} Hz: max |z| = {data['discrete']['max_abs']:.9f}")
    if args.plot:
        from drake_pfl.studies.plotting import plot_poles

        results = [
            result if mode == result.controller else linearize(scenario.with_controller_mode(mode))
            for mode in CONTROLLER_MODES
        ]
        plot_poles(results, Path(args.plot), title=f"Closed-loop poles, {resolve_scenario_path(args.scenario).stem}")
        print(f"wrote {args.plot}", file=sys.stderr if args.json else sys.stdout)
    return 0


def cmd_reproduce(args) -> int:
    from drake_pfl.studies.outputs import prepare_output_dir
    from drake_pfl.studies.reproduce.run import REPRODUCE_NAMES, reproduce

    allowed = list(REPRODUCE_NAMES)
    names = list(dict.fromkeys(args.only)) if args.only else allowed
    for name in names:
        if name not in allowed:
            raise CliError(f"--only {name}: not one of reproduce's scenarios; allowed values: {', '.join(allowed)}")
    if args.jobs is not None and args.jobs < 1:
        raise CliError(f"--jobs must be at least 1, got {args.jobs}")
    prepare_output_dir(Path(args.out), what="--out", replace=False)
    meshcat = start_meshcat() if args.meshcat else None
    reproduce(Path(args.out), names, meshcat=meshcat, quick=args.quick, force=args.force, jobs=args.jobs)
    return 0


def cmd_play(args) -> int:
    from drake_pfl.apps.play import PlaySession

    scenario = load_scenario(args.scenario, controller=args.controller)
    check_option("--realtime-rate", args.realtime_rate, kind="nonnegative", high=1e3)
    if args.duration is not None:
        check_option("--duration", args.duration, high=MAX_DURATION_S, unit=" s")
    meshcat = start_meshcat()
    session = PlaySession(scenario, meshcat, realtime_rate=args.realtime_rate)
    print(
        f"open {meshcat.web_url()} ; sliders set the reference, buttons switch the controller, "
        "push the load, reset and stop",
        flush=True,
    )
    session.run(duration=args.duration)
    return 0


def cmd_kpis(args) -> int:
    from drake_pfl.studies.outputs import prepare_output_dir
    from drake_pfl.studies.reproduce.table_ii import run_table_ii

    out = Path(args.out)
    for path in args.scenarios:
        load_scenario(path)  # bad input fails before any run
    prepare_output_dir(out, what="--out", replace=False)
    run_table_ii(out, args.scenarios)
    print((out / "table_ii.md").read_text())
    print(f"wrote {out / 'table_ii.md'} and {out / 'table_ii.csv'}")
    return 0


def cmd_diagram(args) -> int:
    from drake_pfl.apps.draw_diagram import draw_diagram
    from drake_pfl.studies.outputs import prepare_output_dir

    name = resolve_scenario_path(args.scenario).stem
    out = Path(args.out) if args.out else RUNS_DIR / "diagrams" / f"{name}_diagram.dot"
    prepare_output_dir(out.parent, what="--out", replace=False)
    written = draw_diagram(load_scenario(args.scenario), out)
    for path in written:
        print(f"wrote {path}")
    if len(written) == 1:  # say why there is no drawing beside the source
        print("no SVG: Graphviz's `dot` is not installed (apt-get install graphviz)", file=sys.stderr)
    return 0


def cmd_campaign(args) -> int:
    from drake_pfl.studies.campaign import run_campaign

    if args.workers < 1:
        raise CliError(f"--workers must be at least 1, got {args.workers}")
    out = Path(args.out) if args.out else RUNS_DIR / "campaigns" / Path(args.campaign).stem
    if args.runs is not None:
        check_option("--runs", args.runs, kind="integer", low=1, high=100000)
    check_option("--connect-timeout", args.connect_timeout, high=3600.0, unit=" s")
    rows = run_campaign(
        args.campaign,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        runs=args.runs,
        connect_timeout=args.connect_timeout,
    )
    ok = sum(r["success"] for r in rows)
    print(
        f"{ok} of {len(rows)} runs succeeded; {out / 'summary.md'}, {out / 'histograms.png'}, "
        f"worst cases in {out / 'worst'}/"
    )
    return 0


SCENARIO_HELP = "a shipped scenario's name (" + ", ".join(shipped_scenarios()) + ") or a scenario YAML file"


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-pfl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "simulate",
        help="simulate a scenario's closed loop",
        description=(
            "Simulates a scenario's sampled closed loop and writes OUT/summary.json, trajectory.npz, "
            "joint_angles.png, wrench.png (and .pdf; with an estimator estimate.npz and "
            "estimation_error.png; with --meshcat meshcat.html). A 30 s run takes a few seconds on the "
            "true state, about half a minute on estimated state."
        ),
    )
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument("--controller", choices=CONTROLLER_MODES, help="override controller.mode")
    p.add_argument("--out", help="output folder (default runs/SCENARIO/CONTROLLER)")
    p.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    p.add_argument("--meshcat", action="store_true", help="show in Meshcat (localhost) and save meshcat.html")
    p.add_argument(
        "--no-wait",
        dest="wait",
        action="store_false",
        help="with --meshcat: exit after the run instead of serving until Ctrl-C",
    )
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "linearize",
        help="closed-loop poles by Drake's Linearize",
        description=(
            "Finds the closed loop's equilibrium and prints the continuous-time poles (Drake's Linearize)"
            " and the eigenvalues of the sampled loop; --json prints them as JSON, --plot draws both "
            "controllers' poles. Takes a second or two."
        ),
    )
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument("--controller", choices=CONTROLLER_MODES, help="override controller.mode")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plot", help="draw the poles of both controllers into this PNG/PDF")
    p.set_defaults(func=cmd_linearize)

    p = sub.add_parser(
        "play",
        help="an interactive real-time session in Meshcat",
        description=(
            "Runs the scenario in real time in Meshcat (on localhost) with sliders for the reference and "
            "the wind and buttons to switch controllers, push the load, reset and stop. Writes nothing."
        ),
    )
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument("--controller", choices=CONTROLLER_MODES, help="the controller to start with")
    p.add_argument("--duration", type=float, help="stop after this much simulated time [s] (default: at Stop)")
    p.add_argument("--realtime-rate", type=float, default=1.0, help="target real-time rate (default 1)")
    p.set_defaults(func=cmd_play)

    p = sub.add_parser(
        "kpis",
        help="the paper's Table II KPIs of scenarios (PFL-C)",
        description=(
            "Runs each scenario with PFL-C and its noise-free twin and writes OUT/table_ii.md and "
            "table_ii.csv with the paper's rows beside ours. About a minute per scenario on estimated "
            "state."
        ),
    )
    p.add_argument("scenarios", nargs="+", help="scenario names or YAML files, e.g. case_a uncertain")
    p.add_argument(
        "--out",
        default=str(RUNS_DIR / "kpis"),
        help="output folder for table_ii.md and table_ii.csv (default runs/kpis)",
    )
    p.set_defaults(func=cmd_kpis)

    p = sub.add_parser(
        "campaign",
        help="a Monte Carlo robustness campaign, local or on Dask",
        description=(
            "Runs a campaign file's perturbed runs on local worker processes or a Dask scheduler and "
            "writes OUT/results.csv (one row per run, as it finishes; re-running resumes), summary.md, "
            "histograms.png and the worst runs as replayable scenarios in worst/. A few seconds per run "
            "of 20 s."
        ),
    )
    p.add_argument("campaign", help="campaign YAML file (see diagrams/campaign_mismatch.yaml)")
    p.add_argument("--out", help="output folder (default runs/campaigns/NAME); re-running resumes")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--scheduler", help="a Dask scheduler address (tcp://host:port) to run on instead")
    p.add_argument("--runs", type=int, help="override the campaign's run count (a finished campaign can be extended)")
    p.add_argument(
        "--connect-timeout", type=float, default=10.0, help="seconds to wait for the Dask scheduler (default 10)"
    )
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser(
        "diagram",
        help="draw a scenario's diagram (Graphviz)",
        description=(
            "Writes the Graphviz source of the scenario's diagram (and an SVG beside it when Graphviz's "
            "dot is installed). Takes a second."
        ),
    )
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument(
        "--out", help="the .dot file (default runs/diagrams/SCENARIO_diagram.dot; an SVG beside it with Graphviz)"
    )
    p.set_defaults(func=cmd_diagram)

    p = sub.add_parser(
        "reproduce",
        help="run the paper's scenarios and write a report",
        description="Runs the paper's scenarios (both controllers), the same on the platform's thrusters "
        "(PFL-C) and the crane transport study, and writes OUT/report.html and report.md (each claim: ours, the "
        "paper's, the relative difference, the tolerance and a verdict: matches, differs or no paper number), "
        "claims.json, table_ii.md/.csv/.html/.json (Table II with a verdict per cell), margins.png, motor_lag.png, "
        "crane/ (crane.md, crane.csv, crane.png, crane_swing.png) and per scenario poles.png, eigenvalues.png, "
        "comparison.png, key.json and a folder per controller with its run (with --meshcat also meshcat.html). The "
        "scenarios run on one worker process per core (--jobs); a full run takes about 2.5 minutes on two idle "
        "cores, a little more the first time after installing (it compiles the numba kernels); --quick runs "
        "10 s instead of 30 s and leaves out the claims that need the full run; a rerun reuses "
        "every scenario whose inputs (scenario, package version and source, options) did not change. It starts no "
        "server unless --meshcat is given.",
    )
    p.add_argument("--out", default=str(RESULTS_DIR), help="output folder (default results/)")
    p.add_argument("--only", nargs="+", metavar="SCENARIO", help="run only these scenarios")
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="record each PFL-C run as a replayable meshcat.html (starts Meshcat on localhost)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="10 s runs instead of the scenarios' durations; leaves out the claims and Table II, "
        "which need the full run, and says so in the report",
    )
    p.add_argument("--force", action="store_true", help="rerun every scenario, even those whose inputs did not change")
    p.add_argument(
        "--jobs",
        type=int,
        help="local worker processes the scenarios run on (default: one per core; --meshcat runs them all here)",
    )
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv=None) -> int:
    try:
        args = make_parser().parse_args(argv)
        return args.func(args)
    except (CliError, ConfigError, ControllerError, AnalysisError, WorkerDied) as e:
        print(f"drake-pfl: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 1
    except OSError as e:  # a full disk, a read-only or missing folder: one line
        where = f" ({e.filename})" if e.filename else ""
        print(f"drake-pfl: error: {e.strerror or e}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("drake-pfl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
