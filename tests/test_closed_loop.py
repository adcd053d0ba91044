"""Nonlinear closed-loop runs of the paper's scenarios (30 s each, a few seconds of wall time; the
planar model's shortened in the default suite)."""

import dataclasses

import numpy as np
import pytest

from drake_pfl.builder import CreateScenarioContext, GetPlant, MakeSuspendedPlatformDiagram
from drake_pfl.scenario import JointState, load_scenario
from drake_pfl.studies.analysis import find_equilibrium
from drake_pfl.studies.simulate import simulate


def run(diagrams_dir, name, mode, **changes):
    s = load_scenario(diagrams_dir / f"{name}.yaml", controller=mode)
    return simulate(scenario=dataclasses.replace(s, **changes))


def SLOW(name, *extra):
    """A 30 s run of the full model: a long study (reproduce checks the same claims in CI)."""
    return pytest.param(name, None, *extra, marks=pytest.mark.slow, id=name)


# The planar model's runs in the default suite are shortened (the shipped 30 s in the slow
# ones): PFL-C brings the planar chain within 1e-3 of rest by 10.4 s (2.5e-5 rad, 2.9e-5
# rad/s at 15 s, so the bound keeps a margin of 40 and a loop converging 2 x slower fails it);
# PFL-S settles q2 within 1e-3 by 0.2 s and leaves the cable swinging undamped, its peak to
# peak 0.2676 rad over [5, 10] s as over [25, 30] s.
@pytest.mark.parametrize("name, duration", [SLOW("case_a"), SLOW("case_b"), ("planar_2dof", 15.0)])
def test_pfl_with_coupling_converges(diagrams_dir, name, duration):
    r = run(diagrams_dir, name, "pfl_c", **({} if duration is None else {"duration": duration}))
    assert r.completed, r.reason
    assert r.t[-1] == pytest.approx(duration or 30.0)
    assert np.abs(r.q[-1]).max() < 1e-3
    assert np.abs(r.v[-1]).max() < 1e-3
    # it did start away from the equilibrium
    assert np.abs(r.q[0]).max() >= 0.2


# The planar run's cable keeps 0.2676 rad peak to peak over [5, 10] s as over [25, 30] s (undamped):
# a bound just below it, so that a swing decaying even over tens of seconds fails in 10 s.
@pytest.mark.parametrize(
    "name, duration, min_swing", [SLOW("case_a", 0.05), SLOW("case_b", 0.05), ("planar_2dof", 10.0, 0.25)]
)
def test_standard_pfl_settles_the_load_but_not_the_cable(diagrams_dir, name, duration, min_swing):
    r = run(diagrams_dir, name, "pfl_s", **({} if duration is None else {"duration": duration}))
    assert r.completed, r.reason
    assert r.t[-1] == pytest.approx(duration or 30.0)
    ny, nc = r.scenario.mechanism.num_outputs, r.scenario.mechanism.num_passive
    last = r.t >= r.t[-1] - 5.0
    assert np.abs(r.q[last, ny:]).max() < 1e-3  # q4, q5 settle
    swing = np.ptp(r.q[last, :nc], axis=0)  # q1, q2 keep oscillating
    assert swing.min() > min_swing


@pytest.mark.slow  # a 30 s run (reproduce checks it too)
def test_non_equilibrium_set_point_is_held(diagrams_dir):
    r = run(diagrams_dir, "non_equilibrium", "pfl_c")
    assert r.completed, r.reason
    x_eq = find_equilibrium(r.scenario)
    assert np.abs(r.q[-1] - x_eq[:5]).max() < 1e-3
    assert np.abs(r.q[-1] - r.scenario.x_ref()[:5]).max() < 0.02
    assert np.abs(r.v[-1]).max() < 1e-3


def test_simulated_plant_takes_scenario_parameters_controller_keeps_nominal(diagrams_dir):
    s = load_scenario(diagrams_dir / "case_a.yaml")
    heavy = dataclasses.replace(s, plant=dataclasses.replace(s.plant, load_mass=20.4))
    masses, wrenches = [], []
    for scenario in (s, heavy):
        diagram = MakeSuspendedPlatformDiagram(scenario, loop="continuous")
        context = CreateScenarioContext(diagram, scenario)
        plant = GetPlant(diagram)
        masses.append(plant.CalcTotalMass(plant.GetMyContextFromRoot(context)))
        wrenches.append(diagram.GetOutputPort("wrench").Eval(context))
    assert masses[0] == pytest.approx(5.71)
    assert masses[1] - masses[0] == pytest.approx(20.4 - 1.4)
    # the controller acts on its nominal model: the same wrench at the same state
    np.testing.assert_array_equal(wrenches[0], wrenches[1])
    # and the heavier load changes the response
    a = simulate(scenario=s, t_final=2.0)
    b = simulate(scenario=heavy, t_final=2.0)
    assert np.abs(a.q[-1] - b.q[-1]).max() > 1e-3


def test_a_diverging_run_is_stopped_and_reported(diagrams_dir):
    # A 20 Hz controller with the 1 kHz gains is unstable: the run must say so.
    s = load_scenario(diagrams_dir / "case_a.yaml")
    s.controller.rate_hz = 20.0
    r = simulate(scenario=s, t_final=10.0)
    assert r.outcome == "diverged"
    assert "divergence_velocity" in r.reason or "not finite" in r.reason
    assert r.sim_time_s < 10.0
    assert np.isfinite(r.q).all()


def test_logs_hold_state_wrench_and_reference_at_the_controller_rate(diagrams_dir):
    r = run(diagrams_dir, "case_a", "pfl_c", duration=0.2)
    assert r.q.shape == (201, 5) and r.u.shape == (201, 3) and r.x_ref.shape == (201, 10)
    np.testing.assert_allclose(np.diff(r.t), 1e-3, rtol=1e-9)
    np.testing.assert_allclose(r.q[0], [0.1, 0.2, 0.4, -0.1, -0.2])
    # u[k] is the wrench computed from x[k] and held over [t_k, t_k+1): no sample lag
    from drake_pfl.systems.pfl_controller import PflController

    controller = PflController(r.scenario.model, r.scenario.controller)
    for k in (0, 1, 57, 200):
        x = np.concatenate((r.q[k], r.v[k]))
        np.testing.assert_allclose(r.u[k], controller.CalcWrench(x, r.x_ref[k]), rtol=1e-12)


def test_one_logger_per_publish_period_and_each_output_in_its_rows(diagrams_dir):
    """build_run logs the outputs of one period side by side through one logger (each logger is
    a publish event visited at every step); each output's rows of that log are its own values."""
    from pydrake.systems.primitives import VectorLogSink

    from drake_pfl.studies.simulate import COVARIANCE_LOG_PERIOD, build_run

    s = load_scenario(diagrams_dir / "case_a_thrusters.yaml")
    s.feedback = "estimated"
    r = build_run(s)
    size = {name: r.station.GetOutputPort(name).size() for name in r.logged}
    at_rate = ("state", "wrench", "estimate", "thrust", "thrust_command")
    assert set(r.logged) == {*at_rate, "estimator_covariance"}
    sinks = [system for system in r.root.GetSystems() if isinstance(system, VectorLogSink)]
    assert sorted(sink.get_input_port().size() for sink in sinks) == sorted(
        [sum(size[name] for name in at_rate), size["estimator_covariance"]]
    )
    assert r.logged["estimator_covariance"].logger is not r.logged["state"].logger
    t_end = 0.02
    r.simulator.AdvanceTo(t_end)  # ends with the publish of t_end, before that instant's updates
    station_context = r.station.GetMyContextFromRoot(r.context)
    for name, logged in r.logged.items():
        t, samples = logged.samples(r.context)
        assert t[-1] == t_end and samples.shape == (len(t), size[name])
        np.testing.assert_array_equal(samples[-1], r.station.GetOutputPort(name).Eval(station_context))
        assert np.abs(samples[-1]).max() > 0
    assert len(r.logged["state"].samples(r.context)[0]) == round(t_end * s.controller.rate_hz) + 1
    assert len(r.logged["estimator_covariance"].samples(r.context)[0]) == round(t_end / COVARIANCE_LOG_PERIOD) + 1


@pytest.mark.parametrize("rate_hz, log_period", [(1000.0, 0.01), (100.0, 0.01), (50.0, 0.02), (250.0, 0.012)])
def test_the_covariance_is_logged_at_whole_controller_periods_and_timed_at_its_sample(rate_hz, log_period):
    """P_t is the time of the sample whose P was logged (the one just before each log time), at
    any controller rate: never before t = 0, never a P twice."""
    from drake_pfl.studies.simulate import covariance_log_period

    assert covariance_log_period(rate_hz) == pytest.approx(log_period, rel=1e-12)
    from drake_pfl.checks import Checker

    s = load_scenario("experiment_known_load")  # the experiment's gains: stable at 50 Hz too
    s.controller.rate_hz = s.sensors.platform_imu.rate_hz = s.sensors.load_imu.rate_hz = rate_hz
    s.check(Checker("test"))
    r = simulate(scenario=s, t_final=0.1)
    assert r.outcome == "completed"
    P_t = r.estimation.P_t
    # the log at t = 0 (P before any sample) is dropped; the next holds the sample before it
    assert P_t[0] == pytest.approx(log_period - 1.0 / rate_hz, abs=1e-12)
    np.testing.assert_allclose(np.diff(P_t), log_period, rtol=1e-9)
    # each is a sample time of the run
    assert np.abs(P_t[:, None] - r.t[None, :]).min(axis=1).max() < 1e-9


def test_large_initial_yaw_turns_the_short_way(diagrams_dir):
    """q3 = 2 pi - 0.2 is 0.2 rad from the set point: the platform must not unwind 6 rad."""
    near = run(diagrams_dir, "case_a", "pfl_c", duration=5.0, initial_state=JointState(q=[0.1, 0.2, -0.2, -0.1, -0.2]))
    far = run(
        diagrams_dir,
        "case_a",
        "pfl_c",
        duration=5.0,
        initial_state=JointState(q=[0.1, 0.2, 2 * np.pi - 0.2, -0.1, -0.2]),
    )
    np.testing.assert_allclose(far.u, near.u, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(far.q[-1, 2] - 2 * np.pi, near.q[-1, 2], atol=1e-6)


def test_a_run_into_the_singular_configuration_is_stopped_with_the_reason(diagrams_dir):
    s = load_scenario(diagrams_dir / "case_a.yaml")
    s.initial_state.q = [0.0, np.pi / 2 - 1e-9, 0.0, 0.0, 0.0]
    r = simulate(scenario=s, t_final=1.0)
    assert r.outcome == "controller_refused"
    assert "ill-conditioned" in r.reason and "q = [0.     1.5708" in r.reason
