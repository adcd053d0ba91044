"""Crane moves: simulating a trolley move of the passive suspended platform (no platform wrench),
the load's swing below the trolley, and the KPIs of a move (docs/crane.md).

- `load_swing(plant, x)`: the horizontal deviation of the load from plumb below the suspension
  point, p_WL - p_WS in x and y of the world, at each state.
- `move_kpis(t, swing, stop_time=..., drive_force=...)`: residual swing (peak and RMS of |swing|
  after the trolley's command has come to rest), settling time into a band, peak drive force.
- `simulate_passive_move(crane, move, shaping, ...)`: the crane plant, the drive and the command
  (drake_pfl/systems/crane.py), simulated from rest; its record and KPIs.
- `compare_shaping(...)`: the same move with each shaping kind.
- `crane_move(scenario)`: a crane scenario's closed-loop run (drake_pfl.studies.simulate) and its
  move KPIs, the swing from the chain's 5-DOF state (`chain_load_swing`), the platform's force,
  thrust and the thrusters' energy; `crane_study(out, names)`: the comparison of `CRANE_CASES`
  (crane.md, crane.csv, crane.png, crane_swing.png, report rows).
- `crane_poles(scenario)`: Drake's `Linearize` of the crane's continuous closed loop at rest.
"""

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_pfl.io import write_text
from drake_pfl.model import LOAD_BODY, PlantParameters, apply_plant_parameters, get_mechanism, make_plant
from drake_pfl.systems.crane import (
    SUSPENSION_BODY,
    AddCraneDrive,
    CraneConfig,
    InputShaping,
    MakeTrolleyCommand,
    TrolleyCommand,
    TrolleyMove,
    add_crane_mechanism,
    apply_crane_parameters,
    design_shaper,
    make_crane_plant,
    swing_modes,
)

# Settling band of the residual swing: 1 cm of load offset from plumb (about 0.25 deg of the
# 2.25 m suspension), what a crane operator can place a load to by hand.
SWING_BAND_M = 0.01
LOG_PERIOD_S = 0.005  # samples of the record (uniform, so the RMS is a plain mean)
RESIDUAL_WINDOW_S = 10.0  # how long after the stop the residual swing is measured by default


@dataclasses.dataclass(frozen=True)
class MoveKpis:
    residual_swing_peak: float  # max |swing| after the stop [m]
    residual_swing_rms: float  # RMS of |swing| after the stop [m]
    settling_time: float  # after the stop, until |swing| stays within the band [s]; NaN: never
    peak_drive_force: float  # max over axes and time of |F| [N]; NaN without a force record
    band: float  # the settling band [m]


def load_swing(plant, x) -> np.ndarray:
    """(N, 2): x and y in the world of p_WL - p_WS (load origin minus the suspension point
    `crane`) at each plant state x (N, nx) of `plant` (its default parameters; the geometry
    does not depend on masses)."""
    context = plant.CreateDefaultContext()
    load = plant.GetBodyByName(LOAD_BODY)
    suspension = plant.GetBodyByName(SUSPENSION_BODY)
    out = np.empty((len(x), 2))
    for k, xk in enumerate(np.asarray(x)):
        plant.SetPositionsAndVelocities(context, xk)
        d = (
            plant.EvalBodyPoseInWorld(context, load).translation()
            - plant.EvalBodyPoseInWorld(context, suspension).translation()
        )
        out[k] = d[:2]
    return out


def move_kpis(
    t, swing, *, stop_time: float, drive_force=None, band: float = SWING_BAND_M, window: float | None = None
) -> MoveKpis:
    """KPIs of a move sampled at uniform times t (N,): `swing` (N, 2) from `load_swing`, the
    residual measured on [stop_time, stop_time + window] (window None: to the end of the
    record); `drive_force` (N, 2) over the whole record."""
    t = np.asarray(t, dtype=float)
    magnitude = np.linalg.norm(np.asarray(swing, dtype=float).reshape(len(t), -1), axis=1)
    end = t[-1] if window is None else stop_time + window
    if end > t[-1] + 1e-9:
        raise ValueError(f"the record ends at {t[-1]:g} s, before the residual window's end {end:g} s")
    after = (t >= stop_time - 1e-12) & (t <= end + 1e-12)
    if after.sum() < 2:
        raise ValueError(f"no samples after the stop at {stop_time:g} s (the record ends at {t[-1]:g} s)")
    residual = magnitude[after]
    outside = np.flatnonzero(residual > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == residual.size - 1:
        settling = math.nan
    else:
        settling = float(t[after][outside[-1] + 1] - stop_time)
    force = math.nan if drive_force is None else float(np.max(np.abs(drive_force)))
    return MoveKpis(
        residual_swing_peak=float(residual.max()),
        residual_swing_rms=float(np.sqrt(np.mean(residual**2))),
        settling_time=settling,
        peak_drive_force=force,
        band=band,
    )


@dataclasses.dataclass(frozen=True)
class MoveRun:
    t: np.ndarray  # (N,) [s]
    x: np.ndarray  # (N, nx) crane plant state
    trolley_command: np.ndarray  # (N, 4) [x, y, xdot, ydot]
    drive_force: np.ndarray  # (N, 2) [N]
    swing: np.ndarray  # (N, 2) [m]
    stop_time: float  # end of the (shaped) command [s]
    kpis: MoveKpis
    shaper_times: tuple[float, ...]


def simulate_passive_move(
    crane: CraneConfig,
    move: TrolleyMove,
    shaping: InputShaping,
    *,
    plant_parameters: PlantParameters | None = None,
    window: float = RESIDUAL_WINDOW_S,
    band: float = SWING_BAND_M,
    accuracy: float = 1e-8,
) -> MoveRun:
    """The move from rest (all joints at 0, the trolley at move.start) of the crane plant
    with no platform wrench, the shaper designed for its own swing modes; simulated until
    `window` after the command's stop. Error-controlled RK3 at `accuracy`."""
    from pydrake.multibody.plant import MultibodyPlant

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_crane_mechanism(plant)
    plant.Finalize()
    design_context = plant.CreateDefaultContext()
    if plant_parameters is not None:
        apply_plant_parameters(plant, design_context, plant_parameters)
    apply_crane_parameters(plant, design_context, crane)
    ports = AddCraneDrive(builder, plant, crane, move, shaping, duration=0.0, plant_context=design_context)
    stop = ports.command.end_time
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, LOG_PERIOD_S)
    command_log = LogVectorOutput(ports.trolley_command, builder, LOG_PERIOD_S)
    force_log = LogVectorOutput(ports.drive_force, builder, LOG_PERIOD_S)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if plant_parameters is not None:
        apply_plant_parameters(plant, plant_context, plant_parameters)
    apply_crane_parameters(plant, plant_context, crane)
    for name, value in zip(("trolley_x", "trolley_y"), move.start):
        plant.GetJointByName(name).set_translation(plant_context, value)
    simulator = Simulator(diagram, context)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(accuracy)
    t_final = stop + window
    simulator.AdvanceTo(t_final)
    logs = [log.FindLog(context) for log in (state_log, command_log, force_log)]
    t = logs[0].sample_times()
    x = logs[0].data().T
    swing = load_swing(plant, x)
    force = logs[2].data().T
    kpis = move_kpis(t, swing, stop_time=stop, drive_force=force, band=band)
    return MoveRun(t, x, logs[1].data().T, force, swing, stop, kpis, ports.command.shaper.times)


def compare_shaping(crane: CraneConfig, move: TrolleyMove, kinds, **kwargs) -> dict[str, MoveRun]:
    """`simulate_passive_move` for each shaping kind."""
    return {kind: simulate_passive_move(crane, move, InputShaping(kind=kind), **kwargs) for kind in kinds}


# The transport study: the 5 m move with and without shaping and PFL-C, ideal and thrusters.

# (case, what it is, its scenario on the ideal wrench, on the thrusters or None: the platform is off)
CRANE_CASES = (
    ("passive", "platform off", "crane_passive", None),
    ("shaped", "platform off, zv_two_modes shaping", "crane_shaped", None),
    (
        "pfl_c_feed_forward",
        "PFL-C, trolley acceleration fed forward, plumb set point",
        "crane_pfl_c_feed_forward",
        "crane_pfl_c_feed_forward_thrusters",
    ),
    ("pfl_c", "PFL-C, no feed-forward", "crane_pfl_c", "crane_pfl_c_thrusters"),
    (
        "shaped_pfl_c",
        "zv_two_modes shaping and PFL-C with feed-forward",
        "crane_shaped_pfl_c",
        "crane_shaped_pfl_c_thrusters",
    ),
    (
        "closed_loop_shaped_pfl_c",
        "ZV shaping for the closed loop's mode, PFL-C without feed-forward",
        "crane_closed_loop_shaped_pfl_c",
        "crane_closed_loop_shaped_pfl_c_thrusters",
    ),
)
CRANE_SCENARIOS = tuple(name for case in CRANE_CASES for name in case[2:] if name is not None)
KPI_PERIOD_S = 0.005  # the controller-rate samples thinned to this for the swing and its KPIs
CSV_COLUMNS = (
    "scenario",
    "case",
    "actuation",
    "outcome",
    "stop_time_s",
    "residual_swing_peak_m",
    "residual_swing_rms_m",
    "settling_time_s",
    "largest_swing_during_move_m",
    "peak_platform_force_N",
    "peak_thrust_N",
    "saturation_fraction",
    "energy_J",
)


def trolley_command(scenario) -> TrolleyCommand:
    """The (shaped) trolley command of a crane scenario, as the builder's `AddCrane` makes it:
    the shaper designed for the swing modes of the simulated plant (scenario.plant), passive or
    of the closed loop (shaping.modes)."""
    plant = make_crane_plant()
    design = plant.CreateDefaultContext()
    apply_plant_parameters(plant, design, scenario.plant)
    apply_crane_parameters(plant, design, scenario.crane)
    kind = scenario.shaping.kind
    if kind != "none" and scenario.shaping.modes == "closed_loop":
        from drake_pfl.builder import CraneClosedLoopModes

        modes = CraneClosedLoopModes(scenario)
    else:
        modes = swing_modes(plant, design) if kind != "none" else []
    return MakeTrolleyCommand(
        scenario.trolley_move, scenario.crane, design_shaper(kind, modes), duration=scenario.duration
    )


def chain_load_swing(q) -> np.ndarray:
    """(N, 2): the load's horizontal deviation from plumb below the suspension point at the
    chain's joint angles q (N, 5), by forward kinematics of the fixed model. A translating
    trolley does not change it (the chain's coordinates are relative to the suspension point),
    so the 5-DOF state of a crane run is enough."""
    plant = make_plant(get_mechanism("suspended_platform"))
    q = np.asarray(q, dtype=float)
    return load_swing(plant, np.hstack((q, np.zeros_like(q))))


@dataclasses.dataclass(frozen=True)
class CraneMove:
    """A crane scenario's run and its move KPIs (`crane_move`)."""

    name: str  # the scenario
    actuation: str
    outcome: str
    t: np.ndarray  # (N,) [s], every KPI_PERIOD_S
    swing: np.ndarray  # (N, 2) load deviation from plumb [m]
    stop_time: float  # the (shaped) command's end [s]
    distance: float  # the trolley's travel [m]
    kpis: MoveKpis
    largest_swing_during_move: float  # max |swing| before the stop [m]
    peak_platform_force: float  # max |(F_x, F_y)| of the wrench applied to the platform [N]; NaN: off
    peak_thrust: float  # max over rotors and time [N]; NaN without thrusters
    saturation_fraction: float  # share of samples with a rotor commanded at its limit; NaN
    energy_J: float  # the thrusters' electrical energy over the run [J]; NaN without thrusters

    def csv_row(self, case: str) -> dict:
        k = self.kpis
        return dict(
            scenario=self.name,
            case=case,
            actuation=self.actuation,
            outcome=self.outcome,
            stop_time_s=self.stop_time,
            residual_swing_peak_m=k.residual_swing_peak,
            residual_swing_rms_m=k.residual_swing_rms,
            settling_time_s=k.settling_time,
            largest_swing_during_move_m=self.largest_swing_during_move,
            peak_platform_force_N=self.peak_platform_force,
            peak_thrust_N=self.peak_thrust,
            saturation_fraction=self.saturation_fraction,
            energy_J=self.energy_J,
        )


def crane_move(
    scenario, *, name: str = "crane", window: float = RESIDUAL_WINDOW_S, band: float = SWING_BAND_M
) -> CraneMove:
    """Simulates a crane scenario (drake_pfl.studies.simulate) and measures its move: the
    residual swing on [stop, stop + window] (to the end of the record if shorter), the settling
    time into `band`, the peak force the platform applies (the thrusters' realized wrench with
    actuation: thrusters), peak thrust and the thrusters' electrical energy."""
    from drake_pfl.studies.simulate import simulate  # studies -> builder; imported when used

    if scenario.crane is None:
        raise ValueError(f"scenario {name} has no crane")
    stop = trolley_command(scenario).end_time
    result = simulate(scenario=scenario)
    step = max(1, int(round(KPI_PERIOD_S * scenario.controller.rate_hz)))
    t, q = result.t[::step], result.q[::step]
    swing = chain_load_swing(q)
    end = min(t[-1], stop + window)
    kpis = move_kpis(t, swing, stop_time=stop, band=band, window=end - stop)
    during = np.linalg.norm(swing[t < stop], axis=1)
    peak_thrust = saturation = energy = math.nan
    if scenario.actuation == "none":
        force = math.nan
    elif result.thrusters is not None:
        rec = result.thrusters
        force = float(np.nanmax(np.hypot(rec.u_realized[:, 0], rec.u_realized[:, 1])))
        summary = rec.summary(result.u)
        peak_thrust = float(np.nanmax(rec.thrust))
        saturation = summary["saturation_fraction"]
        energy = math.nan if summary["energy_J"] is None else summary["energy_J"]
    else:
        force = float(np.nanmax(np.hypot(result.u[:, 0], result.u[:, 1])))
    travel = float(np.sum(np.linalg.norm(np.diff(scenario.trolley_move.points(), axis=0), axis=1)))
    return CraneMove(
        name=name,
        actuation=scenario.actuation,
        outcome=result.outcome,
        t=t,
        swing=swing,
        stop_time=stop,
        distance=travel,
        kpis=kpis,
        largest_swing_during_move=float(during.max()) if during.size else math.nan,
        peak_platform_force=force,
        peak_thrust=peak_thrust,
        saturation_fraction=saturation,
        energy_J=energy,
    )


def _case_of(name: str) -> str:
    for case, _, ideal, thrusters in CRANE_CASES:
        if name in (ideal, thrusters):
            return case
    return Path(name).stem


def _fmt(x, scale=1.0, digits=3, nan="—"):
    return nan if x is None or not np.isfinite(x) else f"{x * scale:.{digits}g}"


def write_crane_table(moves: dict, out) -> str:
    """crane.md (a Markdown table) and crane.csv in `out`; returns the Markdown."""
    import csv
    import io as stdio

    rows = [m.csv_row(_case_of(name)) for name, m in moves.items()]
    buffer = stdio.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()})
    write_text(Path(out) / "crane.csv", buffer.getvalue())
    lines = [
        "# Crane transport: trolley moves (docs/crane.md)",
        "",
        f"Residual swing: |load deviation from plumb| from the trolley's stop to {RESIDUAL_WINDOW_S:g} s after it "
        f"(or the record's end); settling into {SWING_BAND_M * 1000:g} mm ('never': still outside at the end).",
        "",
        "| scenario | actuation | outcome | stop [s] | residual peak [mm] | residual RMS [mm] | settling [s] | "
        "largest swing in the move [mm] | peak platform force [N] | peak thrust [N] | at thrust limit | energy [J] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        settling = r["settling_time_s"]
        lines.append(
            f"| {r['scenario']} | {r['actuation']} | {r['outcome']} | {r['stop_time_s']:.2f} | "
            f"{_fmt(r['residual_swing_peak_m'], 1e3)} | {_fmt(r['residual_swing_rms_m'], 1e3)} | "
            f"{'never' if not np.isfinite(settling) else f'{settling:.2f}'} | "
            f"{_fmt(r['largest_swing_during_move_m'], 1e3)} | {_fmt(r['peak_platform_force_N'])} | "
            f"{_fmt(r['peak_thrust_N'])} | {_fmt(r['saturation_fraction'], 100, 2)}"
            f"{'' if not np.isfinite(r['saturation_fraction']) else ' %'} | {_fmt(r['energy_J'], 1, 4)} |"
        )
    text = "\n".join(lines) + "\n"
    write_text(Path(out) / "crane.md", text)
    return text


def _cases(moves: dict) -> list[tuple]:
    """The CRANE_CASES present in `moves`, then a case of its own for every other run."""
    cases = [c for c in CRANE_CASES if c[2] in moves or (c[3] is not None and c[3] in moves)]
    for name, m in moves.items():
        if all(name not in c[2:] for c in CRANE_CASES):
            cases.append((name, "", None, name) if m.actuation == "thrusters" else (name, "", name, None))
    return cases


def plot_crane_comparison(moves: dict, path) -> None:
    """Residual swing peak (log scale) and settling time of each case, ideal and thrusters
    side by side ('never' drawn as a hatched bar at the record's length)."""
    import matplotlib
    from matplotlib.figure import Figure

    from drake_pfl.io import save_figure
    from drake_pfl.studies.plotting import STYLE

    cases = _cases(moves)
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(9.0, 4.2), layout="constrained")
        ax_swing, ax_settle = fig.subplots(1, 2)
        x = np.arange(len(cases))
        width = 0.38
        labelled = set()
        for offset, column, label, color in (
            (-width / 2, 2, "ideal wrench", "tab:blue"),
            (width / 2, 3, "thrusters", "tab:orange"),
        ):
            for i, case in enumerate(cases):
                name = case[column] if column == 3 or case[3] is not None else None
                if column == 2 and case[3] is None:
                    name, pos = case[2], x[i]  # platform off: one bar, centred
                elif column == 3 and case[3] is None:
                    continue
                else:
                    pos = x[i] + offset
                if name not in moves:
                    continue
                m = moves[name]
                first = label not in labelled
                labelled.add(label)
                peak = max(m.kpis.residual_swing_peak, 1e-7)
                ax_swing.bar(pos, peak * 1e3, width, color=color, label=label if first else None)
                settling = m.kpis.settling_time
                if np.isfinite(settling):
                    ax_settle.bar(pos, settling, width, color=color, label=label if first else None)
                    ax_settle.text(pos, settling, f"{settling:.1f}", ha="center", va="bottom", fontsize=8)
                else:
                    length = m.t[-1] - m.stop_time
                    ax_settle.bar(
                        pos, length, width, color="none", edgecolor=color, hatch="//", label=label if first else None
                    )
                    ax_settle.text(pos, length, "never", ha="center", va="bottom", fontsize=8)
        for ax in (ax_swing, ax_settle):
            ax.set_xticks(x, [c[0].replace("pfl_c", "PFL-C").replace("_", "\n") for c in cases], fontsize=8)
            ax.grid(True, axis="y", alpha=0.3)
        ax_swing.set_yscale("log")
        ax_swing.set_ylabel("residual swing peak [mm]")
        ax_swing.set_title("Residual swing after the trolley stops")
        ax_settle.set_ylabel(f"settling into {SWING_BAND_M * 1000:g} mm after the stop [s]")
        ax_settle.set_title("Settling time (hatched: never)")
        ax_swing.legend(loc="upper right")
        save_figure(fig, Path(path))


def plot_crane_swing(moves: dict, path) -> None:
    """|load deviation from plumb| over time of each case (ideal solid, thrusters dashed), the
    trolley's stop marked."""
    import matplotlib
    from matplotlib.figure import Figure

    from drake_pfl.io import save_figure
    from drake_pfl.studies.plotting import STYLE

    panels = [(c[0], [n for n in c[2:] if n is not None and n in moves]) for c in _cases(moves)]
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(8.0, 1.7 * len(panels) + 0.6), layout="constrained")
        axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
        for ax, (title, names) in zip(axes, panels):
            for name in names:
                m = moves[name]
                style = "--" if m.actuation == "thrusters" else "-"
                ax.plot(m.t, np.linalg.norm(m.swing, axis=1) * 1e3, style, label=f"{name} ({m.actuation})")
                ax.axvline(m.stop_time, color="grey", lw=0.8, ls=style)
            ax.axhline(SWING_BAND_M * 1e3, color="tab:red", lw=0.8, ls=":")
            ax.set_title(title.replace("_", " "), fontsize=9)
            ax.set_ylabel("|swing| [mm]")
            ax.legend(loc="upper right", fontsize=7)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t [s] (grey: the trolley stops; red: the settling band)")
        save_figure(fig, Path(path))


def crane_rows(moves: dict) -> list[dict]:
    """One report row per scenario (drake_pfl.studies.reproduce.claims.row's format, no paper
    number, section "crane")."""
    from drake_pfl.studies.reproduce.claims import row
    from drake_pfl.studies.reproduce.paper import PaperFact

    fact = PaperFact("no paper number (beyond the paper)", "docs/crane.md section 8")
    rows = []
    for name, m in moves.items():
        k = m.kpis
        settling = "never" if not np.isfinite(k.settling_time) else f"{k.settling_time:.2f} s"
        force = "platform off"
        if np.isfinite(m.peak_platform_force):
            force = f"peak platform force {m.peak_platform_force:.3g} N"
        thrust = ""
        if np.isfinite(m.peak_thrust):
            thrust = f", peak thrust {m.peak_thrust:.3g} N, energy {m.energy_J:.4g} J"
        ours = (
            f"{m.outcome}; residual swing peak {k.residual_swing_peak * 1e3:.3g} mm, RMS "
            f"{k.residual_swing_rms * 1e3:.3g} mm, settles into {k.band * 1e3:g} mm: {settling}; {force}{thrust}"
        )
        case = _case_of(name).replace("_", " ")
        claim = f"residual swing after the {m.distance:g} m trolley move ({case}, {m.actuation})"
        r = row(
            name,
            claim,
            ours,
            fact,
            None,
            paper_text=fact.value,
            ours_value=k.residual_swing_peak,
            checked="the load's horizontal deviation from plumb from the trolley's stop on; the platform's force "
            "and the thrusters' energy over the run",
        )
        r["section"] = "crane"
        rows.append(r)
    return rows


def crane_study(out, names=CRANE_SCENARIOS, *, progress=print, window: float = RESIDUAL_WINDOW_S) -> list[dict]:
    """Simulates the crane scenarios `names` (shipped names or paths), writes crane.md,
    crane.csv, crane.png (residual swing, settling time) and crane_swing.png (the load's
    deviation over time) into `out`, and returns one report row per scenario."""
    from drake_pfl.scenario import load_scenario

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    moves = {}
    for name in names:
        scenario = load_scenario(name)
        key = Path(name).stem
        start = time.perf_counter()
        moves[key] = crane_move(scenario, name=key, window=window)
        k = moves[key].kpis
        progress(
            f"crane: {key}: {moves[key].outcome}, residual swing peak {k.residual_swing_peak * 1e3:.3g} mm "
            f"({time.perf_counter() - start:.0f} s)"
        )
    write_crane_table(moves, out)
    plot_crane_comparison(moves, out / "crane.png")
    plot_crane_swing(moves, out / "crane_swing.png")
    return crane_rows(moves) + crane_pole_rows(out, "crane_pfl_c_feed_forward")


def crane_pole_rows(out, name: str) -> list[dict]:
    """The poles of a crane scenario's closed loop with the drive's dynamics (crane_poles.json) and
    a report row: the slowest chain poles beside the fixed suspension point's."""
    from drake_pfl.io import write_json
    from drake_pfl.scenario import load_scenario
    from drake_pfl.studies.analysis import linearize
    from drake_pfl.studies.reproduce.claims import row
    from drake_pfl.studies.reproduce.paper import PaperFact

    scenario = load_scenario(name)
    poles = crane_poles(scenario)
    fixed = linearize(dataclasses.replace(scenario, crane=None, trolley_move=None)).poles

    def pairs(z):
        return [[float(c.real), float(c.imag)] for c in z]

    write_json(
        Path(out) / "crane_poles.json", {"scenario": name, "crane": pairs(poles), "fixed_suspension": pairs(fixed)}
    )
    oscillatory = sorted((p for p in poles if p.imag > 1e-6), key=lambda p: -p.real)[:2]
    fact = PaperFact("no paper number (beyond the paper)", "docs/crane.md")
    return [
        dict(
            row(
                name,
                "poles of the closed loop on the crane, the drive's dynamics included "
                "(trolley at rest; crane_poles.json)",
                f"{len(poles)} poles, max Re {abs(poles.real.max()):.2g} 1/s (the drive's integrators at 0); slowest "
                "oscillatory "
                + ", ".join(f"{p.real:.3f} ± {p.imag:.3f}j" for p in oscillatory)
                + f"; fixed suspension max Re {fixed.real.max():.3f} 1/s",
                fact,
                None,
                paper_text=fact.value,
                checked="Drake's Linearize of the continuous loop with the crane plant and drive, "
                "against the fixed model",
            ),
            section="crane",
        )
    ]


# Poles of the crane's closed loop.


def crane_poles(scenario) -> np.ndarray:
    """The poles of the continuous closed loop of a crane scenario about the trolley at rest at
    its start and the chain at rest at q = 0, sorted by real part: the builder's
    `CraneClosedLoopPoles` (Drake's `Linearize`), which a closed-loop shaper is designed from."""
    from drake_pfl.builder import CraneClosedLoopPoles

    return CraneClosedLoopPoles(scenario)
