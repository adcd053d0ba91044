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
                  and the floor of any drag that is a Python system evaluated at every
                  derivative evaluation: `TrivialDrag` in the drag's place (reads the plant's
                  state and the wind, writes zeros)
  runs            the closed loop's CPU time per sample (`advance`, the same as a campaign's
                  run) of case A calm, windy with the trivial drag and windy with the drag,
                  --rounds rounds alternated; the medians of the rounds' ratios to calm (the
                  target of issue 10: a windy run at most 1.3 x a calm one)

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
from drake_pfl.systems.wind import AerodynamicDrag, WindConfig, WindWindow

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
from test_wind import SpatialForceDrag, spatial_force_drag_in_the_builder  # noqa: E402

WIND_W = np.array([6.0, 0.0, 0.0])  # [m/s]
REPEATS = 5


class TrivialDrag(LeafSystem):
    """The floor of a drag in Python: AerodynamicDrag's ports (state, wind_velocity_W in;
    generalized_forces out), its output reading both inputs and writing zeros."""

    def __init__(self, plant, config):
        super().__init__()
        self._state = self.DeclareVectorInputPort("state", plant.num_positions() + plant.num_velocities())
        self._wind = self.DeclareVectorInputPort("wind_velocity_W", 3)
        self._zeros = np.zeros(plant.num_velocities())
        self._output = self.DeclareVectorOutputPort("generalized_forces", plant.num_velocities(), self._Calc)

    def get_state_input_port(self):
        return self._state

    def get_wind_input_port(self):
        return self._wind

    def get_generalized_forces_output_port(self):
        return self._output

    def _Calc(self, context, output):
        self._state.Eval(context)
        self._wind.Eval(context)
        output.SetFromVector(self._zeros)


@contextlib.contextmanager
def trivial_drag_in_the_builder():
    """Within it, the builder's AddWind adds TrivialDrag in place of AerodynamicDrag."""
    drag = builder_module.AerodynamicDrag
    builder_module.AerodynamicDrag = TrivialDrag
    try:
        yield
    finally:
        builder_module.AerodynamicDrag = drag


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
    kernels' take-up) of case A calm, windy with TrivialDrag and windy with the drag."""
    calm = load_scenario(REPO / "diagrams" / "case_a.yaml")
    windy = dataclasses.replace(
        calm, wind=WindConfig(windows=[WindWindow(start=0.0, end=calm.duration + 1.0, velocity=list(WIND_W))])
    )

    def trivial():
        with trivial_drag_in_the_builder():
            return build_run(windy)

    builds = {
        "calm": lambda: build_run(calm),
        "floor: a trivial Python drag": trivial,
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
        print(f"  {name:40s} {us:7.2f}   ({us / d['calm']:.2f} x calm)")
    print(f"\ncase A's closed loop (advance 2.5 -> 8.5 s), CPU us per sample, {args.rounds} rounds alternated:")
    r = runs(args.rounds)
    for name, values in r.items():
        ratio = np.median(np.array(values) / np.array(r["calm"]))
        print(f"  {name:40s} {np.median(values):7.1f}   (median ratio {ratio:.2f} x calm; target windy <= 1.3)")
    print(f"load average after: {load_average()}")


if __name__ == "__main__":
    main()
