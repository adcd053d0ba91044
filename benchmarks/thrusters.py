"""Speed of the thruster actuation: the closed loop against the ideal one, and the allocation.

    python benchmarks/thrusters.py [--duration 10] [--repeats 5] [--calls 2000] [--no-loop]

Printed in one run, with the machine (CPU model, cores) and its load average before and after:

  loop        wall and CPU time of `drake_pfl.studies.simulate.simulate`'s run (its build
              and the logs' collection left out, as benchmarks/realtime.py measures the closed
              loop: `run_simulate`) on case A with the
              ideal actuation (diagrams/case_a.yaml) and with the four thrusters
              (diagrams/case_a_thrusters.yaml), `--duration` simulated seconds each, run
              interleaved `--repeats` rounds and the best of each kept; their ratios (on a
              shared machine the CPU time of the process is the steadier figure), and the
              median and range of each round's ratio (the two runs back to back); the thruster
              loop over the plant alone (benchmarks/realtime.py's baseline, run in each round:
              the performance issue's target of 2.0 applies to it too). The same
              thruster loop without the motor lag (time_constant 0): what its states cost.
              In the loop the controller's update allocates (its mixer, `PflController(...,
              thrusters=)`). Then the floor, without a controller (half the duration): the
              ideal actuation, the thruster motors as the loop adds them (AddThrusterMotors:
              motor lag, limits, rotors, fed held commands) and the `thrusters` block with its
              own allocation system and hold (MakeThrusters(period=)). The three loops also
              interleaved (`--sweeps` sweeps, benchmarks/realtime.py's `interleaved`: each
              advanced in turn 0.25 s at a time), each over the ideal loop: the steadier figure.
              (`simulate` logs the thrust and the command only; `u_realized` is computed from
              them after the run, `realized_wrench`.)
  per call    `ThrustAllocator.solve_closed_form` (four thrusters) and `solve_qp` (eight),
              on feasible and on infeasible wrenches (scaled by the documented priority);
              the `ThrustAllocation` system's `CalcThrustCommand` (compiled kernel, and the
              Python float path it replaces) and `CalcRealizedWrench` (R_PC from the yaw
              included) on the float path. Best of 5 rounds of `--calls`
              calls (fewer for the QP), in microseconds per call.

docs/thrusters.md quotes the figures.
"""

import argparse
import copy
import time

import numpy as np
from machine_info import load_average, machine
from realtime import interleaved, run_simulate, simulate_stepper
from realtime import run as run_configuration

from drake_pfl.model import get_mechanism
from drake_pfl.scenario import load_scenario
from drake_pfl.studies.simulate import MAX_STEP_HAIR
from drake_pfl.systems.pfl_controller import PflController, PflControllerParams
from drake_pfl.systems.thrusters import ThrustAllocation, ThrustAllocator, eight_thrusters, four_thrusters

PLANT_ALONE = "plant alone"


def per_call_us(fn, inputs, rounds: int = 5) -> float:
    """Best of `rounds` of one pass of fn over `inputs`, per call [us]."""
    best = np.inf
    for _ in range(rounds):
        start = time.perf_counter()
        for x in inputs:
            fn(x)
        best = min(best, time.perf_counter() - start)
    return 1e6 * best / len(inputs)


def wrenches(allocator: ThrustAllocator, count: int, *, feasible: bool, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    c = allocator.config
    if feasible:
        return [allocator.B @ rng.uniform(c.min_thrust, c.max_thrust, c.count) for _ in range(count)]
    # Forces well beyond the set's reach (about 40 N for four 28 N thrusters), torques within.
    F = rng.normal(0.0, 1.0, (count, 2))
    F *= (150.0 / np.linalg.norm(F, axis=1))[:, None]
    return [np.array([Fx, Fy, tz]) for (Fx, Fy), tz in zip(F, rng.uniform(-3.0, 3.0, count))]


def allocation_figures(calls: int) -> list[tuple[str, float]]:
    four, eight = ThrustAllocator(four_thrusters()), ThrustAllocator(eight_thrusters())
    qp_calls = max(calls // 10, 20)
    rows = []
    for label, feasible in (("feasible", True), ("infeasible", False)):
        u = wrenches(four, calls, feasible=feasible, seed=1)
        rows.append((f"closed form, four thrusters, {label}", per_call_us(four.solve_closed_form, u)))
        u8 = wrenches(eight, qp_calls, feasible=feasible, seed=2)
        rows.append((f"QP, eight thrusters, {label}", per_call_us(eight.solve_qp, u8)))
        rows.append((f"QP, four thrusters, {label}", per_call_us(four.solve_qp, u[:qp_calls])))
    mechanism = get_mechanism("suspended_platform")
    system = ThrustAllocation(mechanism.name, four_thrusters())
    rng = np.random.default_rng(3)
    states = [np.concatenate((rng.uniform(-1.0, 1.0, 5), np.zeros(5))) for _ in range(calls)]
    system.use_compiled_kernel()  # (a run takes it up after COMPILE_AFTER_CALLS samples)
    for label, feasible in (("feasible", True), ("infeasible", False)):
        u = wrenches(four, calls, feasible=feasible, seed=4)
        pairs = list(zip(u, states))
        rows.append(
            (
                f"ThrustAllocation.CalcThrustCommand (compiled), {label}",
                per_call_us(lambda p: system.CalcThrustCommand(*p), pairs),
            )
        )
        rows.append(
            (
                f"ThrustAllocation.CalcThrustCommand (Python), {label}",
                per_call_us(lambda p: system._thrust_command_python(*p), pairs),
            )
        )
    f = [four.solve(ui) for ui in u]
    pairs = list(zip(f, states))
    rows.append(("ThrustAllocation.CalcRealizedWrench", per_call_us(lambda p: system.CalcRealizedWrench(*p), pairs)))
    return rows


def no_lag_scenario(scenario):
    """`scenario` with its motors' time constant 0: what the motor lag's four states cost."""
    no_lag = copy.deepcopy(scenario)
    no_lag.thrusters.time_constant = 0.0
    return no_lag


def loop_figures(duration: float, repeats: int) -> tuple[dict[str, tuple[float, float]], list[float], list[float]]:
    """(wall, CPU) seconds, best of `repeats`, per configuration (and the plant alone, the
    performance issue's baseline: benchmarks/realtime.py's); each round's CPU ratio thrusters /
    ideal (the two run back to back, so a slow spell of the machine hits both), and thrusters /
    plant alone."""
    scenarios = {name: load_scenario(name) for name in ("case_a", "case_a_thrusters")}
    scenarios["case_a_thrusters, no motor lag"] = no_lag_scenario(scenarios["case_a_thrusters"])
    # numba's import and the kernels' load, once per process (runs take them up after
    # COMPILE_AFTER_CALLS samples).
    PflController("suspended_platform", PflControllerParams()).use_compiled_kernel()
    ThrustAllocation("suspended_platform", four_thrusters()).use_compiled_kernel()
    best = {name: (np.inf, np.inf) for name in scenarios}
    best[PLANT_ALONE] = (np.inf, np.inf)
    plant_scenario = copy.deepcopy(scenarios["case_a"])
    plant_scenario.duration = duration
    ratios, over_plant = [], []
    for _ in range(repeats):
        round_cpu = {}
        (wall, cpu), _, _ = run_configuration(plant_scenario, "plant")  # the baseline of issue 10
        best[PLANT_ALONE] = (min(best[PLANT_ALONE][0], wall), min(best[PLANT_ALONE][1], cpu))
        round_cpu[PLANT_ALONE] = cpu
        for name, scenario in scenarios.items():
            # The run alone, as benchmarks/realtime.py measures it (the build and the logs'
            # collection left out: they are not the loop, and the plant alone has neither).
            wall, cpu = run_simulate(scenario, t_final=duration)
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
            round_cpu[name] = cpu
        ratios.append(round_cpu["case_a_thrusters"] / round_cpu["case_a"])
        over_plant.append(round_cpu["case_a_thrusters"] / round_cpu[PLANT_ALONE])
    return best, ratios, over_plant


def primitive_floor(duration: float, repeats: int) -> dict[str, float]:
    """CPU seconds (best of `repeats`) of the plant with its actuation fed a constant command
    through a C++ ZeroOrderHold at 1 kHz, no controller: the ideal actuation (a Propeller of
    u's components), the thruster motors as the closed loop adds them (AddThrusterMotors: motor
    lag, limits, the four rotors' Propeller; the held commands come from the controller's mixer,
    here a constant) and the `thrusters` block with its own allocation system (MakeThrusters
    with period: the allocation fed the plant's state, then a ZeroOrderHold).
    Case A's integrator and initial state."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

    from drake_pfl.builder import AddPlant, AddPlatformActuation
    from drake_pfl.systems.thrusters import AddThrusterMotors, MakeThrusters

    scenario = load_scenario("case_a_thrusters")
    config, period = scenario.thrusters, 1.0 / scenario.controller.rate_hz

    def held(builder, value):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        hold = builder.AddSystem(ZeroOrderHold(period, len(value)))
        builder.Connect(source.get_output_port(), hold.get_input_port())
        return hold.get_output_port()

    def build(kind):
        builder = DiagramBuilder()
        plant = AddPlant(builder, scenario).plant
        if kind == "ideal actuation":
            actuation = AddPlatformActuation(builder, plant, scenario.mechanism)
            builder.Connect(held(builder, [1.0, 2.0, 0.1]), actuation.wrench)
            forces = actuation.spatial_forces
        elif kind == "thruster motors (the loop's)":
            motors = AddThrusterMotors(builder, plant, config)
            builder.Connect(held(builder, np.full(config.count, 5.0)), motors.thrust_command)
            builder.Connect(plant.get_body_poses_output_port(), motors.body_poses)
            forces = motors.spatial_forces
        else:
            thrusters = builder.AddSystem(MakeThrusters(plant, scenario.mechanism, config, period=period))
            builder.Connect(held(builder, [1.0, 2.0, 0.1]), thrusters.GetInputPort("wrench"))
            builder.Connect(plant.get_state_output_port(), thrusters.GetInputPort("state"))
            builder.Connect(plant.get_body_poses_output_port(), thrusters.GetInputPort("body_poses"))
            forces = thrusters.GetOutputPort("spatial_forces")
        builder.Connect(forces, plant.get_applied_spatial_force_input_port())
        simulator = Simulator(builder.Build())
        settings = copy.copy(scenario.simulator)
        settings.max_step_size = period * (1 + MAX_STEP_HAIR)  # as simulate() sets it
        ApplySimulatorConfig(settings, simulator)
        plant.SetPositionsAndVelocities(
            plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()),
            np.concatenate((scenario.q0(), scenario.v0())),
        )
        return simulator

    kinds = ("ideal actuation", "thruster motors (the loop's)", "block + own allocation")
    best = dict.fromkeys(kinds, np.inf)
    for _ in range(repeats):
        for kind in kinds:
            simulator = build(kind)
            simulator.Initialize()
            cpu = time.process_time()
            simulator.AdvanceTo(duration)
            best[kind] = min(best[kind], time.process_time() - cpu)
    return best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per loop run")
    parser.add_argument("--repeats", type=int, default=5, help="rounds of the loop runs (best kept)")
    parser.add_argument("--calls", type=int, default=2000, help="calls per round of the per-call figures")
    parser.add_argument("--no-loop", action="store_true", help="only the per-call figures")
    parser.add_argument("--sweeps", type=int, default=3, help="sweeps of the interleaved loop figures")
    args = parser.parse_args(argv)
    print(f"machine: {machine()}")
    print(f"load average before: {load_average()}")
    if not args.no_loop:
        best, ratios, over_plant = loop_figures(args.duration, args.repeats)
        (ideal, ideal_cpu), (thrusters, thrusters_cpu) = best["case_a"], best["case_a_thrusters"]
        per_s = args.duration
        print(f"\nloop, simulate(), {args.duration:g} s simulated, best of {args.repeats} (wall | CPU of the process):")
        print(f"  case_a (ideal actuation)   {ideal:7.2f} s | {ideal_cpu:6.2f} s  ({ideal / per_s:.3f} s wall per s)")
        thr = f"{thrusters:7.2f} s | {thrusters_cpu:6.2f} s  ({thrusters / per_s:.3f} s wall per s)"
        print(f"  case_a_thrusters           {thr}")
        print(f"  ratio thrusters / ideal    {thrusters / ideal:7.2f}   | {thrusters_cpu / ideal_cpu:6.2f}")
        print(
            f"  ratio per round (CPU, the two back to back): median {np.median(ratios):.2f}, "
            f"range {min(ratios):.2f}-{max(ratios):.2f} over {len(ratios)} rounds"
        )
        plant_cpu = best[PLANT_ALONE][1]
        print(
            f"  case_a_thrusters / plant alone over these {args.duration:g} s (issue 10's baseline; its 2.0 "
            f"is judged on 30 s, benchmarks/realtime.py): best of each "
            f"{thrusters_cpu / plant_cpu:.2f}; per round median {np.median(over_plant):.2f}, "
            f"range {min(over_plant):.2f}-{max(over_plant):.2f}"
        )
        lag_wall, lag_cpu = best["case_a_thrusters, no motor lag"]
        print(
            f"  case_a_thrusters, no motor lag {lag_wall:7.2f} s | {lag_cpu:6.2f} s  "
            f"({lag_cpu / ideal_cpu:.2f} x ideal: the lag's four states cost "
            f"{1e6 * (thrusters_cpu - lag_cpu) / (per_s * 1000):.0f} us per 1 ms sample)"
        )
        # The same loops interleaved (benchmarks/realtime.py's `interleaved`: every one advanced
        # in turn 0.25 s at a time, so that a slow spell of the host hits them alike), against
        # the ideal loop.
        ideal_scenario, thruster_scenario = (load_scenario(name) for name in ("case_a", "case_a_thrusters"))
        steppers = {
            "case_a": lambda: simulate_stepper(ideal_scenario),
            "case_a_thrusters": lambda: simulate_stepper(thruster_scenario),
            "case_a_thrusters, no motor lag": lambda: simulate_stepper(no_lag_scenario(thruster_scenario)),
        }
        period = 1.0 / ideal_scenario.controller.rate_hz
        per_sweep, _, _ = interleaved(steppers, args.duration, period, sweeps=args.sweeps)
        sweeps = f"{args.sweeps} sweep{'s' if args.sweeps != 1 else ''}"
        print(f"  interleaved, {sweeps} of {args.duration:g} s (CPU / the ideal loop's over each sweep):")
        for name in ("case_a_thrusters", "case_a_thrusters, no motor lag"):
            values = [sweep[name] for sweep in per_sweep]
            met = "met" if np.median(values) <= 1.2 else "NOT met"
            verdict = "" if "lag" in name else f" (target <= 1.2: {met})"
            print(f"    {name:31s} {' '.join(f'{v:.3f}' for v in values)}, median {np.median(values):.3f}{verdict}")
        floor = primitive_floor(args.duration / 2, args.repeats)
        ideal_floor = floor["ideal actuation"]
        print(
            f"\nno controller, {args.duration / 2:g} s, a constant command held at 1 kHz (CPU, best of {args.repeats}):"
        )
        for kind, cpu in floor.items():
            extra = 1e6 * (cpu - ideal_floor) / (args.duration / 2 * 1000)
            print(
                f"  {kind:28s} {cpu:6.2f} s  {cpu / ideal_floor:5.2f} x the ideal actuation "
                f"({extra:+.1f} us per sample)"
            )
    print("\nper call [us], best of 5 rounds:")
    for label, us in allocation_figures(args.calls):
        print(f"  {label:<60s} {us:8.1f}")
    print(f"\nload average after: {load_average()}")


if __name__ == "__main__":
    main()
