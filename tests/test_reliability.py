"""Runs that go wrong end quickly with the right outcome, and bad input is one line."""

import dataclasses
import re
import time

import numpy as np
import pytest

from drake_pfl.checks import ConfigError
from drake_pfl.scenario import JointState, load_scenario
from drake_pfl.studies.simulate import OUTCOMES, simulate

HUGE_GAINS = (
    "controller: {Kpy: [1.0e7, 1.0e7, 1.0e7], Kdy: [1.0e7, 1.0e7, 1.0e7], Kpc: [1.0e7, 1.0e7], Kdc: [1.0e7, 1.0e7]}\n"
)


def write(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("duration", [0.001, 0.003])
def test_huge_gains_diverge_at_once_instead_of_crawling(tmp_path, duration):
    """All gains 1e7: the joint speeds pass divergence_velocity within the first sample; the
    run says so at once (it used to exit 0 at 0.001 s and hang at 0.003 s)."""
    s = load_scenario(write(tmp_path, HUGE_GAINS + "initial_state: {q: [0.1, 0.2, 0.4, -0.1, -0.2]}\n"))
    start = time.perf_counter()
    r = simulate(scenario=s, t_final=duration)
    assert time.perf_counter() - start < 10.0
    assert r.outcome == "diverged" and "divergence_velocity" in r.reason
    assert not r.completed


def test_the_final_state_is_checked(tmp_path):
    """A run shorter than one sample period is still judged on its final state."""
    s = load_scenario(write(tmp_path, "divergence_velocity: 1.0e-6\ninitial_state: {v: [0, 0, 0.001, 0, 0]}\n"))
    r = simulate(scenario=s, t_final=0.0005)
    assert r.outcome == "diverged"


def test_singular_start_is_a_controller_refusal_not_a_divergence(tmp_path):
    s = load_scenario(write(tmp_path, "initial_state: {q: [0.0, 1.5707963, 0.0, 0.0, 0.0]}\n"))
    r = simulate(scenario=s, t_final=0.1)
    assert r.outcome == "controller_refused" and "ill-conditioned" in r.reason
    summary = r.summary()  # writable: no NaN reaches JSON
    assert summary["outcome"] == "controller_refused"


def test_a_programming_error_is_raised_not_reported_as_a_divergence(monkeypatch):
    from drake_pfl.systems import pfl_controller

    def broken(self, *args, **kwargs):
        raise TypeError("a bug")

    monkeypatch.setattr(pfl_controller.PflController_[float], "CalcWrench", broken)
    with pytest.raises(TypeError, match="a bug"):
        simulate(scenario=load_scenario("case_a"), t_final=0.01)


def test_outcomes_are_documented():
    assert set(OUTCOMES) == {"completed", "diverged", "controller_refused", "estimator_failed", "stalled"}


@pytest.mark.parametrize(
    "text, match",
    [
        ("plant: {platform_mass: 1.0e-3}\n", r"'plant.platform_mass' must be at least 0.01 kg"),
        ("controller: {rate_hz: 1.0e9}\n", r"'controller.rate_hz' must be at most 100000 Hz"),
        ("divergence_velocity: 1.0e9\n", r"'divergence_velocity' must be at most 10000 rad/s"),
        ("random_seed: 18446744073709551616\n", r"'random_seed' must be an integer from 0 to 4294967295"),
        ("wind: {windows: [1, 2]}\n", r"'wind.windows\[0\]' must be a mapping"),
        ("simulator: {integration_scheme: cenic}\n", r"'simulator.integration_scheme' is 'cenic'"),
        ("actuation: off\n", r"'actuation' must be a string, got False \(YAML reads yes/no/on/off"),
        ("[" * 100000 + "]" * 100000 + "\n", r"nested too deeply|not valid YAML|expected a mapping"),
    ],
)
def test_bad_values_get_one_line(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match) as e:
        load_scenario(write(tmp_path, text))
    assert "\n" not in str(e.value)


def test_undecodable_and_oversized_files_get_one_line(tmp_path):
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match=r"not UTF-8 text"):
        load_scenario(binary)
    utf16 = tmp_path / "utf16.yaml"
    utf16.write_text("duration: 5\n", encoding="utf-16")
    with pytest.raises(ConfigError, match=r"not UTF-8 text"):
        load_scenario(utf16)
    big = tmp_path / "big.yaml"
    big.write_text("initial_state:\n  q: [" + ", ".join(["0.0"] * 400000) + "]\n")
    with pytest.raises(ConfigError, match=r"limited to 1048576 bytes"):
        load_scenario(big)
    with pytest.raises(ConfigError, match=r"is not a regular file"):
        load_scenario(tmp_path)


def test_yaml_syntax_errors_name_file_line_and_column(tmp_path):
    path = write(tmp_path, "duration: 5\ncontroller: {mode: pfl_c\n")
    with pytest.raises(ConfigError, match=rf"{path.name}:\d+:\d+: not valid YAML"):
        load_scenario(path)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["simulate", "case_a", "--duration", "inf"], r"'--duration' must be a positive finite number, got inf"),
        (["simulate", "case_a", "--duration", "-5"], r"'--duration' must be a positive finite number"),
        (["play", "case_a", "--realtime-rate", "-1"], r"'--realtime-rate' must be zero or positive"),
        (["play", "case_a", "--duration", "-5"], r"'--duration' must be a positive finite number"),
        (["simulate", "no_such_scenario"], r"neither a file nor a shipped scenario"),
    ],
)
def test_command_line_values_are_checked_like_fields(argv, match, capsys):
    from drake_pfl.apps.cli import main

    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err


def test_a_stalled_integrator_is_stopped_with_the_reason(monkeypatch):
    """An integrator forced to crawl (a huge accuracy demand with tiny steps) is stopped by the
    watch rather than running for hours."""
    import drake_pfl.studies.simulate as simulate_module

    monkeypatch.setattr(simulate_module, "STALL_STEP_S", 1.0)  # every step counts as short
    monkeypatch.setattr(simulate_module, "STALL_STEPS", 50)
    s = load_scenario("case_a")
    s = dataclasses.replace(s, initial_state=JointState(q=[0.1, 0.2, 0.4, -0.1, -0.2]))
    r = simulate(scenario=s, t_final=1.0)
    assert r.outcome == "stalled" and "integrator stalled" in r.reason
    assert r.sim_time_s < 0.2


def test_less_than_a_period_in_the_wall_time_bound_is_a_stall(monkeypatch):
    """Between samples (the integrator's steps shorter than the period: 1 ms at 100 Hz) the watch
    bounds the wall time per controller period; with the bound at zero the first such step stops
    the run as stalled, with the reason."""
    import drake_pfl.studies.simulate as simulate_module

    monkeypatch.setattr(simulate_module, "STALL_WALL_S", 0.0)
    s = load_scenario("case_a")
    s.controller.rate_hz = 100.0
    r = simulate(scenario=s, t_final=1.0)
    assert r.outcome == "stalled" and "less than one controller period" in r.reason
    assert r.sim_time_s < 0.01


@pytest.mark.parametrize("tester", ["controller", "watch"])
@pytest.mark.parametrize("watch_test", ["python", "compiled"])
@pytest.mark.parametrize("speed_rows", ["as_found", "reversed"])
def test_a_run_stops_at_the_first_sample_whose_joint_speed_passes_divergence_velocity(
    speed_rows, watch_test, tester, monkeypatch
):
    """Every sample's state is tested: with the bound at 0.95 of the largest joint speed of the
    free run, the run stops at the first sample past it, with the samples before it logged.
    Fed the plant's whole true state (case A), the sampled controller tests each sample itself
    (`builder.SampleWatch`; its update reads that state anyway) and ends the run, and the watch
    leaves the samples to it; without that (SampleWatch off here, as for estimated feedback or a
    crane) the watch reads the plant's own state at every sample, also with the speeds' rows not
    one slice of the state (reversed: the watch's general path, which the common step's branch
    must agree with). A run of 0.3 s tests each sample in Python; one of 0.6 s takes its kernels
    up at the start (`take_up_kernels`): the controller's test is then its compiled sample
    kernel's, the watch's its compiled test (counted here). The same stop, logs and reason
    either way."""
    import drake_pfl.builder as builder_module
    import drake_pfl.studies.simulate as simulate_module
    from drake_pfl.systems import pfl_controller

    if speed_rows == "reversed":
        view = simulate_module._plant_state_view
        monkeypatch.setattr(simulate_module, "_plant_state_view", lambda run: (view(run)[0], view(run)[1][::-1]))
    if tester == "watch":
        monkeypatch.setattr(builder_module, "SampleWatch", lambda scenario, interactive=False: None)
    t_final = {"python": 0.3, "compiled": 0.6}[watch_test]
    kernel, calls = simulate_module.compiled_within(), []
    if watch_test == "compiled" and kernel is None:
        pytest.skip("numba not installed (or DRAKE_PFL_NO_NUMBA)")
    if kernel is not None:
        monkeypatch.setattr(
            simulate_module, "compiled_within", lambda: lambda x, rows, v: calls.append(1) or kernel(x, rows, v)
        )
    reasons = []  # the controller's own tests that found a divergence
    rule = pfl_controller.divergence_reason
    monkeypatch.setattr(
        pfl_controller, "divergence_reason", lambda *args: (lambda r: (r and reasons.append(r)) or r)(rule(*args))
    )
    s = load_scenario("case_a")
    free = simulate(scenario=s, t_final=t_final)
    speeds = np.abs(free.v).max(axis=1)
    s.divergence_velocity = 0.95 * speeds.max()
    k = int(np.argmax(speeds > s.divergence_velocity))
    assert k > 5  # samples before the stop: their logs are compared below
    calls.clear()
    r = simulate(scenario=s, t_final=t_final)
    assert r.outcome == "diverged" and "above divergence_velocity" in r.reason
    assert r.sim_time_s == pytest.approx(free.t[k], abs=1e-12) and len(r.t) == k
    np.testing.assert_array_equal(r.q, free.q[:k])
    if tester == "controller":
        assert reasons == [r.reason] and not calls  # its one finding is the run's reason
    else:
        assert not reasons and ((len(calls) >= k) if watch_test == "compiled" else not calls)


def test_the_watchs_compiled_test_decides_as_its_rule():
    """The compiled test of a sample (`compiled_within`) against the rule with its reasons
    (`checks.divergence_reason`): finite states within the bound, at it, past it either way, a
    NaN or an infinity in a position or a speed, and finite states whose sum overflows."""
    from drake_pfl.checks import divergence_reason
    from drake_pfl.studies.simulate import compiled_within

    kernel = compiled_within()
    if kernel is None:
        pytest.skip("numba not installed (or DRAKE_PFL_NO_NUMBA)")
    rng = np.random.default_rng(4)
    v_max, rows = 3.0, np.arange(5, 10)
    states = [rng.uniform(-2.9, 2.9, 10) for _ in range(20)]
    for i in range(10):
        for value in (v_max, -v_max, np.nextafter(v_max, 10), -np.nextafter(v_max, 10), np.nan, np.inf, -np.inf):
            x = states[i].copy()
            x[i] = value
            states.append(x)
    states.append(np.concatenate((np.full(5, 1e308), np.zeros(5))))  # finite, the sum is not
    for x in states:
        view = x.copy()
        view.setflags(write=False)  # as the plant's state view is
        assert kernel(view, rows, v_max) == (divergence_reason(x, 0.0, v_max, 5) == ""), x
    # The controller's sample kernel, which tests the samples where the controller is fed the
    # plant's whole true state: with the bound it acts where it acts without one and the rule
    # finds no divergence, and nowhere else.
    from drake_pfl.systems.pfl_controller import _SF_V_MAX, PflController, PflControllerParams

    controller = PflController("suspended_platform", PflControllerParams(), period=1e-3, divergence_velocity=v_max)
    assert controller.use_compiled_kernel() and controller._sample is not None
    sample, floats, ints, M, h, _, no_thrusts = controller._sample
    unbounded = floats.copy()
    assert floats[_SF_V_MAX] == v_max
    unbounded[_SF_V_MAX] = np.inf
    x_ref, acted = np.zeros(10), 0
    for x in states:
        view = x.copy()
        view.setflags(write=False)  # as the update passes it
        free = sample(view, x_ref, unbounded, ints, M, h, np.empty(3), no_thrusts)
        acted += free
        assert sample(view, x_ref, floats, ints, M, h, np.empty(3), no_thrusts) == (
            free and divergence_reason(x, 0.0, v_max, 5) == ""
        ), x
    assert acted > 20  # the law acts on most of them (it refuses near q2 = +-pi/2)


def test_the_crane_trolleys_speed_is_no_joint_speed_of_the_divergence_watch():
    """The bound applies to the chain's joints (by name), not to the crane's trolley, which
    drives at 1 m/s here: a bound just above the chain's largest speed lets the run finish."""
    s = load_scenario("crane_pfl_c")
    free = simulate(scenario=s, t_final=6.0)
    chain_max = np.abs(free.v).max()
    assert chain_max < 0.5  # [rad/s]; the trolley's 1.0 m/s is above the bound below
    s.divergence_velocity = 1.05 * chain_max
    assert simulate(scenario=s, t_final=6.0).outcome == "completed"


def test_a_scenario_changed_after_loading_is_checked_again_when_run():
    """simulate checks the scenario it is given: a controller rate that the IMUs' 1 kHz no
    longer divides is a one-line ConfigError naming the field, not an estimator dividing by 0."""
    s = load_scenario("case_a_estimated")
    s.controller.rate_hz = 100.0
    with pytest.raises(ConfigError, match=r"field 'sensors\.platform_imu\.rate_hz' must divide controller\.rate_hz"):
        simulate(scenario=s, t_final=0.01)


def test_the_controller_tests_the_samples_only_where_it_is_fed_the_plants_whole_true_state():
    """`builder.SampleWatch`: the sampled controller gets the run's divergence bound on true-state
    feedback with a fixed suspension point only (not observed or estimated feedback, whose
    estimator updates its own state at the samples; not the crane, whose controller sees the
    chain only; not play's session); and `advance` leaves the samples to it only where it is the
    one system with a state that events update (not beside a sampled drag's hold)."""
    from pydrake.systems.framework import DiagramBuilder

    from drake_pfl.builder import CONTROLLER, AddSuspendedPlatform, SampleWatch
    from drake_pfl.studies.simulate import _the_only_state_update, build_run

    def bound(scenario, **options):
        builder = DiagramBuilder()
        AddSuspendedPlatform(builder, scenario, **options)
        diagram = builder.Build()
        name = f"{CONTROLLER}_pfl_c" if options else CONTROLLER
        return diagram.GetSubsystemByName(name).divergence_velocity()

    case_a = load_scenario("case_a")
    assert bound(case_a) == SampleWatch(case_a) == case_a.divergence_velocity
    assert bound(load_scenario("case_a_thrusters")) == case_a.divergence_velocity
    observed = dataclasses.replace(load_scenario("case_a_estimated"), feedback="observed")
    for scenario in (load_scenario("case_a_estimated"), observed, load_scenario("crane_pfl_c")):
        assert SampleWatch(scenario) is None and bound(scenario) is None, scenario.feedback
    assert SampleWatch(case_a, interactive=True) is None and bound(case_a, interactive=True) is None
    run = build_run(case_a)
    assert _the_only_state_update(run.root, run.root.GetSubsystemByName(CONTROLLER))
    windy = load_scenario("wind_heavy_load")
    windy.wind.drag_update = "sampled"
    run = build_run(windy)
    controller = run.root.GetSubsystemByName(CONTROLLER)
    assert controller.divergence_velocity() == windy.divergence_velocity  # it tests; the watch too
    assert not _the_only_state_update(run.root, controller)


def test_a_termination_that_is_no_divergence_is_raised_not_reported():
    """A run ended by a system for a reason the watch's rule does not find (here the controller's
    bound no longer the scenario's: changed after build_run) is raised with the reason, never
    reported as a divergence."""
    from drake_pfl.studies.simulate import advance, build_run

    s = load_scenario("case_a")
    s = dataclasses.replace(s, initial_state=JointState(q=[0.1, 0.2, 0.4, -0.1, -0.2]), divergence_velocity=0.3)
    run = build_run(s)
    run.scenario.divergence_velocity = 50.0
    with pytest.raises(RuntimeError, match=r"which is no divergence by divergence_velocity = 50 rad/s"):
        advance(run, 0.5)


def test_a_step_that_ends_just_before_a_sample_is_still_the_watchs_to_test(monkeypatch):
    """Where the controller tests the samples, the watch leaves it only the steps that end at a
    sample time: a step of a blow-up that ends within the last microsecond before a sample (the
    error-controlled integrator shrinking its steps) is tested by the watch, as before, so the
    run stops there with the same time and reason as with the watch alone (found by an outside
    review: case B, all gains 3e4, the bound just under the speed at that step)."""
    import drake_pfl.builder as builder_module
    from drake_pfl.systems.pfl_controller import resolve_gains

    s = load_scenario("case_b")
    gains = resolve_gains(s.controller, s.mechanism)
    s.controller = dataclasses.replace(s.controller, **{k: [3e4] * len(v) for k, v in gains.items()})
    s.divergence_velocity = 830.822
    fused = simulate(scenario=s, t_final=0.05)
    monkeypatch.setattr(builder_module, "SampleWatch", lambda scenario, interactive=False: None)
    alone = simulate(scenario=s, t_final=0.05)
    assert fused.outcome == alone.outcome == "diverged"
    assert 0.0009 < alone.sim_time_s < 0.001  # off the sample grid: the case under test
    assert (fused.sim_time_s, fused.reason, len(fused.t)) == (alone.sim_time_s, alone.reason, len(alone.t))
