"""The drag's cost per evaluation: the generalized-force drag against the spatial-force one it
replaced (kept in tests/test_wind.py as `SpatialForceDrag`, the reference of its tests).

    python benchmarks/wind.py [--calls 20000] [--rounds 4]

Printed, in microseconds per call (the least CPU time of 5 repeats of --calls calls, each after a
change of the plant's state so that nothing is cached; CPU time: the machine may be shared):

  drag output     the drag's output port evaluated on its own diagram (plant, constant wind, drag),
                  less the same loop evaluating only the plant's velocity kinematics (which the
                  plant's dynamics compute anyway): the compiled kernel, the spatial forces
                  (the body-velocity list in, a list of two forces out), and the call of the
                  plant's Jacobians path alone (`plant_generalized_forces`: the drag's path
                  before COMPILE_AFTER_CALLS calls and without numba)
  derivatives     the time derivatives of case A's sampled diagram (diagrams/case_a.yaml):
                  calm, and with a steady 6 m/s wind (as benchmarks/campaign.py) by the
                  generalized-force drag and by the spatial-force one, and windy / calm: what
                  bounds a windy campaign against a calm one (three evaluations per RK3 step);
                  and two floors of a drag that is a Python system evaluated at every
                  derivative evaluation: `TrivialDrag` in the drag's place (its structure: the
                  Multiplexer of state and wind into one Python call that evaluates its input
                  and writes zeros), and the same call on the plant's state alone with no wind
                  source (the least any drag in Python costs)
  runs            the closed loop's CPU time per sample (`advance` from 2.5 s to 8.5 s, after
                  an `advance` to 2.5 s: the second call initializes the simulator again, as
                  every call does) of case A calm, windy with the two floors and windy with the
                  drag, --rounds rounds alternated; the medians of the rounds' ratios to calm
                  (the target of issue 10: a windy run at most 1.3 x a calm one)

with the machine and its load average before and after (benchmarks/machine_info.py).
"""

import argparse
import contextlib
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from machine_info import load_average, machine
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from drake_pfl import builder as builder_module
from drake_pfl.builder import CreateScenarioContext, MakeSuspendedPlatformDiagram
from drake_pfl.model import get_mechanism, make_plant
from drake_pfl.scenario import load_scenario
from drake_pfl.studies.simulate import advance, build_run
from drake_pfl.systems.wind import AerodynamicDrag, DragForces, WindConfig, WindWindow

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
from test_wind import SpatialForceDrag, spatial_force_drag_in_the_builder  # noqa: E402

WIND_W = np.array([6.0, 0.0, 0.0])  # [m/s]
REPEATS = 5


def _evaluate_and_write_zeros(self, context, output):
    """A drag's Python call with no arithmetic: its one vector input evaluated, zeros written
    into the output (as the compiled drag writes into it)."""
    self._input.Eval(context)
    output.get_mutable_value().fill(0.0)


class _TrivialForces(LeafSystem):
    """One vector input (`u`), output `generalized_forces` by `_evaluate_and_write_zeros`."""

    def __init__(self, size: int, nv: int):
        super().__init__()
        self._input = self.DeclareVectorInputPort("u", size)
        self.DeclareVectorOutputPort("generalized_forces", nv, self._CalcGeneralizedForces)

    _CalcGeneralizedForces = _evaluate_and_write_zeros


class _NoArithmeticDragForces(DragForces):
    """DragForces whose output is `_evaluate_and_write_zeros`."""

    _CalcGeneralizedForces = _evaluate_and_write_zeros


class TrivialDrag(AerodynamicDrag):
    """The floor of AerodynamicDrag: its own structure (the Multiplexer joining the plant's state
    and the wind into one Python leaf, the same ports), with a leaf that evaluates its input and
    writes zeros."""

    FORCES = _NoArithmeticDragForces


def _add_state_only_drag(builder, plant, scenario, *, gust=False):
    """AddWind's stand-in for the floor on the state alone: no wind source, `_TrivialForces` on
    the plant's state into its applied generalized forces."""
    assert not gust
    nx, nv = plant.num_positions() + plant.num_velocities(), plant.num_velocities()
    forces = builder.AddNamedSystem("aerodynamic_drag", _TrivialForces(nx, nv))
    builder.Connect(plant.get_state_output_port(), forces.get_input_port())
    builder.Connect(forces.get_output_port(), plant.get_applied_generalized_force_input_port())
    return None


@contextlib.contextmanager
def trivial_drag_in_the_builder(*, wind_input: bool = True):
    """Within it, the builder's drag is a floor: TrivialDrag in AerodynamicDrag's place
    (`wind_input`), or `_TrivialForces` on the plant's state alone, with no wind source (the
    least any drag in Python costs: one input, one call per derivative evaluation)."""
    name, stand_in = ("AerodynamicDrag", TrivialDrag) if wind_input else ("AddWind", _add_state_only_drag)
    original = getattr(builder_module, name)
    setattr(builder_module, name, stand_in)
    try:
        yield
    finally:
        setattr(builder_module, name, original)


def per_call_us(step, calls: int) -> float:
    """The least over REPEATS of the CPU time per call of step(i), i = 0 .. calls - 1."""
    times = []
    for _ in range(REPEATS):
        start = time.process_time()
        for i in range(calls):
            step(i)
        times.append((time.process_time() - start) / calls)
    return 1e6 * min(times)


def drag_outputs(calls: int) -> dict[str, float]:
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", make_plant(get_mechanism("suspended_platform")))
    wind = builder.AddNamedSystem("wind", ConstantVectorSource(WIND_W))
    config = WindConfig()
    drags = {
        "compiled kernel": AerodynamicDrag(plant, config),
        "spatial forces (before)": SpatialForceDrag(plant, config),
    }
    for name, drag in drags.items():
        builder.AddNamedSystem(name, drag)
        builder.Connect(wind.get_output_port(), drag.get_wind_input_port())
        if isinstance(drag, AerodynamicDrag):
            builder.Connect(plant.get_state_output_port(), drag.get_state_input_port())
        else:
            builder.Connect(plant.get_body_spatial_velocities_output_port(), drag.get_body_velocities_input_port())
    kernel = drags["compiled kernel"]
    if not kernel.use_compiled_kernel():
        del drags["compiled kernel"]  # numba off or missing
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    rng = np.random.default_rng(0)
    states = rng.uniform(-1.0, 1.0, (calls, plant.num_positions() + plant.num_velocities()))
    body = plant.GetBodyByName("load")

    def baseline(i):
        plant.SetPositionsAndVelocities(plant_context, states[i])
        plant.EvalBodySpatialVelocityInWorld(plant_context, body)

    def evaluate(drag):
        port, drag_context = drag.get_output_port(), drag.GetMyContextFromRoot(context)

        def step(i):
            plant.SetPositionsAndVelocities(plant_context, states[i])
            plant.EvalBodySpatialVelocityInWorld(plant_context, body)
            port.Eval(drag_context)

        return step

    def plant_path(i):
        baseline(i)
        kernel.forces.plant_generalized_forces(states[i], WIND_W)

    base = per_call_us(baseline, calls)
    results = {name: per_call_us(evaluate(drag), calls) - base for name, drag in drags.items()}
    results["plant's Jacobians (the call)"] = per_call_us(plant_path, calls) - base
    return results


def derivatives(calls: int) -> dict[str, float]:
    calm = load_scenario(REPO / "diagrams" / "case_a.yaml")
    windy = dataclasses.replace(
        calm, wind=WindConfig(windows=[WindWindow(start=0.0, end=calm.duration + 1.0, velocity=list(WIND_W))])
    )
    diagrams = {"calm": MakeSuspendedPlatformDiagram(calm), "windy": MakeSuspendedPlatformDiagram(windy)}
    with spatial_force_drag_in_the_builder():
        diagrams["windy, spatial forces (before)"] = MakeSuspendedPlatformDiagram(windy)
    with trivial_drag_in_the_builder():
        diagrams["floor: windy, a trivial Python drag"] = MakeSuspendedPlatformDiagram(windy)
    with trivial_drag_in_the_builder(wind_input=False):
        diagrams["floor: a trivial Python call on the state"] = MakeSuspendedPlatformDiagram(windy)
    rng = np.random.default_rng(1)
    results = {}
    for name, diagram in diagrams.items():
        context = CreateScenarioContext(diagram, calm)
        for system in diagram.GetSystems():  # the drag as in a run, past its first calls
            if isinstance(system, AerodynamicDrag):
                system.use_compiled_kernel()
        x0 = context.get_continuous_state_vector().CopyToVector()
        states = x0 + rng.uniform(-0.05, 0.05, (calls, len(x0)))
        derivative = diagram.AllocateTimeDerivatives()

        def step(i, diagram=diagram, context=context, states=states, derivative=derivative):
            context.SetContinuousState(states[i])
            diagram.CalcTimeDerivatives(context, derivative)

        results[name] = per_call_us(step, calls)
    return results


def runs(rounds: int, start: float = 2.5, end: float = 8.5) -> dict[str, list[float]]:
    """{name: [CPU us per sample of each round]} of `advance` from `start` to `end` s (past the
    kernels' take-up) of case A calm, windy with the two floors and windy with the drag."""
    calm = load_scenario(REPO / "diagrams" / "case_a.yaml")
    windy = dataclasses.replace(
        calm, wind=WindConfig(windows=[WindWindow(start=0.0, end=calm.duration + 1.0, velocity=list(WIND_W))])
    )

    def floor(wind_input):
        def build():
            with trivial_drag_in_the_builder(wind_input=wind_input):
                return build_run(windy)

        return build

    builds = {
        "calm": lambda: build_run(calm),
        "floor: a trivial Python call on the state": floor(False),
        "floor: a trivial Python drag": floor(True),
        "windy": lambda: build_run(windy),
    }
    results = {name: [] for name in builds}
    for r in range(rounds):
        for name in list(builds) if r % 2 == 0 else list(builds)[::-1]:
            run = builds[name]()
            advance(run, start)
            cpu = time.process_time()
            outcome = advance(run, end)
            if outcome.outcome != "completed":
                raise SystemExit(f"{name}: {outcome.outcome}: {outcome.reason}")
            results[name].append(1e6 * (time.process_time() - cpu) / ((end - start) * calm.controller.rate_hz))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=4)
    args = parser.parse_args()
    print(machine())
    print(f"load average before: {load_average()}")
    print(f"\ndrag output, us per call (beyond the plant's velocity kinematics), {args.calls} calls:")
    for name, us in drag_outputs(args.calls).items():
        print(f"  {name:28s} {us:7.2f}")
    print("\ncase A's time derivatives, us per evaluation:")
    d = derivatives(args.calls)
    for name, us in d.items():
        print(f"  {name:42s} {us:7.2f}   ({us / d['calm']:.2f} x calm)")
    print(f"\ncase A's closed loop (advance 2.5 -> 8.5 s), CPU us per sample, {args.rounds} rounds alternated:")
    r = runs(args.rounds)
    for name, values in r.items():
        ratio = np.median(np.array(values) / np.array(r["calm"]))
        print(f"  {name:42s} {np.median(values):7.1f}   (median ratio {ratio:.2f} x calm; target windy <= 1.3)")
    print(f"load average after: {load_average()}")


if __name__ == "__main__":
    main()
