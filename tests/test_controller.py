"""PflController against a direct numpy transcription of the paper's equations."""

import dataclasses

import numpy as np
import pytest
from test_model import L1, L2, M_C2, M_L, planar_closed_form

from drake_pfl.model import calc_wrench_jacobian, get_mechanism, make_plant
from drake_pfl.systems.pfl_controller import (
    ControllerError,
    IllConditionedError,
    PflController,
    PflControllerParams,
    resolve_gains,
)


def paper_law(M, Cv, g, J_u, x, x_ref, gains, *, ny, coupling, compensation=True):
    """eq:dyn_y_pd+_var, eq:extract, eq:u_2, eq:qa_ref, eq:qa_ref_bar, u:proposed."""
    n = M.shape[0]
    nc = n - ny
    B = np.vstack((np.eye(ny), np.zeros((nc, ny))))
    A = np.hstack((np.zeros((nc, ny)), np.eye(nc)))
    Kpy, Kdy, Kpc, Kdc = (np.diag(gains[k]) for k in ("Kpy", "Kdy", "Kpc", "Kdc"))
    if not compensation:
        Cv, g = np.zeros(n), np.zeros(n)
    Minv = np.linalg.inv(M)
    e = x - x_ref
    y_t, yd_t = B.T @ e[:n], B.T @ e[n:]
    qc_t, qcd_t = A @ e[:n], A @ e[n:]
    Lambda_y = np.linalg.inv(B.T @ Minv @ J_u.T)
    mu_y = Lambda_y @ B.T @ Minv @ Cv
    rho_y = Lambda_y @ B.T @ Minv @ g
    mu_c = A @ Minv @ Cv
    rho_c = A @ Minv @ g
    lambda_c = A @ Minv @ J_u.T
    G = Lambda_y @ np.vstack((np.eye(nc), np.zeros((ny - nc, nc))))
    R = mu_y + rho_y - Kdy @ yd_t - Kpy @ y_t
    lcG_inv = np.linalg.inv(lambda_c @ G)
    v_a = lcG_inv @ (mu_c + rho_c - lambda_c @ R - Kdc @ qcd_t - Kpc @ qc_t)
    if coupling:
        v_a = v_a + lcG_inv @ lambda_c @ (-Kdy @ yd_t - Kpy @ y_t)
    return G @ v_a + R


def planar_coriolis(q, v):
    """C(q, qdot) qdot of the planar double pendulum, by hand."""
    a = (M_C2 * L2 / 2 + M_L * L2) * L1
    s2 = np.sin(q[1])
    return np.array([-a * s2 * (2 * v[0] * v[1] + v[1] ** 2), a * s2 * v[0] ** 2])


@pytest.mark.parametrize("mode", ["pfl_s", "pfl_c"])
@pytest.mark.parametrize("compensation", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_planar_controller_matches_closed_form_law(mode, compensation, seed):
    """Fully independent of Drake: closed-form M, C qdot, g and J_u = [L1, 0]."""
    mech = get_mechanism("planar_double_pendulum")
    params = PflControllerParams(mode=mode, compensation=compensation)
    controller = PflController(mech.name, params)
    rng = np.random.default_rng(seed)
    x, x_ref = rng.uniform(-1, 1, 4), rng.uniform(-0.3, 0.3, 4)
    q, v = x[:2], x[2:]
    M, g = planar_closed_form(q)
    expected = paper_law(
        M,
        planar_coriolis(q, v),
        g,
        np.array([[L1, 0.0]]),
        x,
        x_ref,
        resolve_gains(params, mech),
        ny=1,
        coupling=mode == "pfl_c",
        compensation=compensation,
    )
    np.testing.assert_allclose(controller.CalcWrench(x, x_ref), expected, rtol=1e-9)


@pytest.mark.parametrize("mode", ["pfl_s", "pfl_c"])
@pytest.mark.parametrize("compensation", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_full_controller_matches_numpy_transcription(mode, compensation, seed):
    mech = get_mechanism("suspended_platform")
    params = PflControllerParams(mode=mode, compensation=compensation, Kpy=[18, 18, 0.35], Kdy=[13, 13, 0.15])
    controller = PflController(mech.name, params)
    plant = make_plant(mech)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(seed)
    x, x_ref = rng.uniform(-1, 1, 10), rng.uniform(-0.3, 0.3, 10)
    plant.SetPositionsAndVelocities(context, x)
    expected = paper_law(
        plant.CalcMassMatrix(context),
        plant.CalcBiasTerm(context),
        -plant.CalcGravityGeneralizedForces(context),
        calc_wrench_jacobian(plant, context, mech),
        x,
        x_ref,
        resolve_gains(params, mech),
        ny=3,
        coupling=mode == "pfl_c",
        compensation=compensation,
    )
    np.testing.assert_allclose(controller.CalcWrench(x, x_ref), expected, rtol=1e-9)


def test_output_port_and_autodiff_copy_agree():
    from pydrake.autodiffutils import ExtractValue

    controller = PflController("suspended_platform", PflControllerParams())
    x, x_ref = np.linspace(-0.5, 0.5, 10), np.zeros(10)
    context = controller.CreateDefaultContext()
    controller.get_state_input_port().FixValue(context, x)
    controller.get_reference_input_port().FixValue(context, x_ref)
    u = controller.get_wrench_output_port().Eval(context)
    np.testing.assert_allclose(u, controller.CalcWrench(x, x_ref), rtol=1e-15)
    ad = controller.ToAutoDiffXd()
    ad_context = ad.CreateDefaultContext()
    ad_context.SetTimeStateAndParametersFrom(context)
    ad.get_state_input_port().FixValue(ad_context, x)
    ad.get_reference_input_port().FixValue(ad_context, x_ref)
    u_ad = ExtractValue(ad.get_wrench_output_port().Eval(ad_context)).ravel()
    np.testing.assert_allclose(u_ad, u, rtol=1e-12)


def test_zero_error_at_rest_means_zero_wrench():
    controller = PflController("suspended_platform", PflControllerParams())
    np.testing.assert_allclose(controller.CalcWrench(np.zeros(10), np.zeros(10)), 0.0, atol=1e-12)


def test_planar_default_gains_are_the_corresponding_joints_of_the_full_model():
    gains = resolve_gains(PflControllerParams(), get_mechanism("planar_double_pendulum"))
    assert gains["Kpy"].tolist() == [4230.0] and gains["Kdy"].tolist() == [3950.0]
    assert gains["Kpc"].tolist() == [2200.0] and gains["Kdc"].tolist() == [50.0]


def test_singular_configuration_raises_with_configuration_and_condition_number():
    controller = PflController("suspended_platform", PflControllerParams())
    x = np.zeros(10)
    x[1] = np.pi / 2  # q2 = pi/2: the q1 and q3 axes align
    match = r"ill-conditioned \(1-norm condition number .* at q = \[ *0\. +1\.5708"
    with pytest.raises(IllConditionedError, match=match):
        controller.CalcWrench(x, np.zeros(10))


def test_non_finite_state_raises_instead_of_passing_nan_on():
    controller = PflController("suspended_platform", PflControllerParams())
    x = np.zeros(10)
    x[6] = np.nan
    with pytest.raises(ControllerError, match="non-finite state"):
        controller.CalcWrench(x, np.zeros(10))


def test_bad_mode_is_rejected():
    with pytest.raises(ValueError, match="controller.mode is 'pfl'; allowed values: pfl_s, pfl_c"):
        PflController("suspended_platform", PflControllerParams(mode="pfl"))


def test_singular_lambda_c_G_names_the_load_swing():
    controller = PflController("suspended_platform", PflControllerParams())
    x = np.zeros(10)
    x[4] = np.pi / 2  # q5 = pi/2: the load cable horizontal
    with pytest.raises(IllConditionedError, match=r"lambda_c G is ill-conditioned .* load's swing"):
        controller.CalcWrench(x, np.zeros(10))


def test_gravity_compensation_holds_a_plumb_load_at_rest():
    """At rest with zero error, the wrench must cancel gravity on the outputs exactly:
    with a wrong sign of g the true plant would accelerate."""
    from drake_pfl.scenario import Scenario
    from drake_pfl.studies.analysis import find_equilibrium

    s = Scenario()
    s.reference.q = [-0.1, -0.5, 0.0, 0.1, 0.5]
    x_eq = find_equilibrium(s)  # the load plumb beneath the swung-out platform
    mech = get_mechanism("suspended_platform")
    controller = PflController(mech.name, PflControllerParams())
    u = controller.CalcWrench(x_eq, x_eq)  # zero error: u = rho_y (+ coupling terms = 0)
    plant = make_plant(mech)
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, x_eq)
    tau = calc_wrench_jacobian(plant, context, mech).T @ u + plant.CalcGravityGeneralizedForces(context)
    qdd = np.linalg.solve(plant.CalcMassMatrix(context), tau)
    assert np.abs(u).max() > 5.0  # a real load to carry
    assert np.abs(qdd).max() < 1e-8


def test_yaw_error_is_wrapped():
    controller = PflController("suspended_platform", PflControllerParams())
    x = np.array([0.1, 0.2, -0.2, -0.1, -0.2, 0, 0, 0, 0, 0])
    x_turned = x.copy()
    x_turned[2] += 2 * np.pi
    np.testing.assert_allclose(
        controller.CalcWrench(x_turned, np.zeros(10)), controller.CalcWrench(x, np.zeros(10)), rtol=1e-9
    )


def test_later_edits_of_params_do_not_reach_the_controller():
    params = PflControllerParams(mode="pfl_c")
    controller = PflController("planar_double_pendulum", params)
    x = np.array([0.2, -0.1, 0.3, 0.1])
    u = controller.CalcWrench(x, np.zeros(4))
    params.mode, params.Kpy = "pfl_s", [1.0]
    np.testing.assert_allclose(controller.CalcWrench(x, np.zeros(4)), u)
    from pydrake.autodiffutils import ExtractValue

    ad = controller.ToAutoDiffXd()  # what Linearize differentiates
    np.testing.assert_allclose(ExtractValue(ad.CalcWrench(x.astype(object), np.zeros(4))).ravel(), u, rtol=1e-12)


# The lean float path against the expression path (the AutoDiffXd copy's values).
MECHANISM_STATES = {
    # Positions within the paper's workspace (|q| <= 1.2 rad, away from q2, q5 = +-pi/2),
    # brisk velocities and a reference offset.
    "suspended_platform": 5,
    "planar_double_pendulum": 2,
}


def random_states(n, count, seed, q_max=1.2):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        x = np.concatenate((rng.uniform(-q_max, q_max, n), rng.uniform(-3.0, 3.0, n)))
        yield x, np.concatenate((rng.uniform(-0.5, 0.5, n), rng.uniform(-0.2, 0.2, n)))


def autodiff_values(controller_ad, x, x_ref):
    from pydrake.autodiffutils import ExtractValue

    return ExtractValue(controller_ad.CalcWrench(x.astype(object), x_ref.astype(object))).ravel()


@pytest.mark.parametrize("mechanism", sorted(MECHANISM_STATES))
@pytest.mark.parametrize("mode", ["pfl_s", "pfl_c"])
@pytest.mark.parametrize("compensation", [True, False])
def test_lean_float_path_equals_the_expression_path(mechanism, mode, compensation):
    controller = PflController(mechanism, PflControllerParams(mode=mode, compensation=compensation))
    ad = controller.ToAutoDiffXd()
    assert controller.evaluates_lean() and not ad.evaluates_lean()
    worst = 0.0
    for x, x_ref in random_states(MECHANISM_STATES[mechanism], 200, seed=len(mode) + compensation):
        u = controller.CalcWrench(x, x_ref)
        expected = autodiff_values(ad, x, x_ref)
        worst = max(worst, np.abs(u - expected).max() / np.abs(expected).max())
    assert worst < 1e-12


@pytest.mark.parametrize("mode", ["pfl_s", "pfl_c"])
def test_lean_float_path_equals_the_paper_transcription(mode):
    mech = get_mechanism("suspended_platform")
    params = PflControllerParams(mode=mode)
    controller = PflController(mech.name, params)
    plant = make_plant(mech)
    context = plant.CreateDefaultContext()
    for x, x_ref in random_states(5, 50, seed=7):
        plant.SetPositionsAndVelocities(context, x)
        expected = paper_law(
            plant.CalcMassMatrix(context),
            plant.CalcBiasTerm(context),
            -plant.CalcGravityGeneralizedForces(context),
            calc_wrench_jacobian(plant, context, mech),
            x,
            x_ref,
            resolve_gains(params, mech),
            ny=3,
            coupling=mode == "pfl_c",
        )
        u = controller.CalcWrench(x, x_ref)
        assert np.abs(u - expected).max() < 1e-12 * np.abs(expected).max()


def refusal(controller, x, x_ref):
    """The matrix named by the refusal at (x, x_ref), or None if the controller acts."""
    try:
        controller.CalcWrench(x, x_ref)
    except IllConditionedError as e:
        return str(e).split(" is ill-conditioned")[0]
    return None


def test_lean_path_refuses_at_the_same_states():
    """States around q2 = +-pi/2 (Lambda_y) and q5 = +-pi/2 (lambda_c G), both ways."""
    params = PflControllerParams(max_condition_number=300.0)
    controller = PflController("suspended_platform", params)
    ad = controller.ToAutoDiffXd()
    rng = np.random.default_rng(3)
    counts = {None: 0, "PflController: Lambda_y^-1 = B^T M^-1 J_u^T": 0, "PflController: lambda_c G": 0}
    for _ in range(400):
        x = np.concatenate((rng.uniform(-1.0, 1.0, 5), rng.uniform(-1.0, 1.0, 5)))
        x[rng.choice([1, 4])] = rng.choice([-1, 1]) * np.pi / 2 + rng.uniform(-0.03, 0.03)
        x_ref = np.zeros(10)
        expected = refusal(ad, x.astype(object), x_ref.astype(object))
        assert refusal(controller, x, x_ref) == expected
        counts[expected] += 1
    assert min(counts.values()) > 40  # each outcome often enough to matter


def test_lean_path_rejects_non_finite_reference():
    controller = PflController("suspended_platform", PflControllerParams())
    x_ref = np.zeros(10)
    x_ref[3] = np.inf
    with pytest.raises(ControllerError, match="non-finite state"):
        controller.CalcWrench(np.zeros(10), x_ref)


@pytest.mark.parametrize("mechanism", sorted(MECHANISM_STATES))
def test_lean_output_jacobian_equals_the_plants(mechanism):
    """The closed form of J_y the lean path fitted (L1 cos q2, L1, sin q2 and 1 for the full
    model, by hand) against the plant's Jacobian at random configurations, the whole circle."""
    mech = get_mechanism(mechanism)
    controller = PflController(mechanism, PflControllerParams())
    plant = make_plant(mech)
    context = plant.CreateDefaultContext()
    n, ny = plant.num_positions(), mech.num_outputs
    rng = np.random.default_rng(11)
    for _ in range(100):
        x = np.concatenate((rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n)))
        plant.SetPositionsAndVelocities(context, x)
        expected = calc_wrench_jacobian(plant, context, mech)[:, :ny]
        J_y = np.reshape(controller.output_jacobian(x), (ny, ny))
        assert np.abs(J_y - expected).max() < 1e-14
        if mechanism == "suspended_platform":
            c2, s2 = np.cos(x[1]), np.sin(x[1])
            np.testing.assert_allclose(J_y, [[L1 * c2, 0, 0], [0, L1, 0], [s2, 0, 1]], rtol=0, atol=1e-15)
        else:
            np.testing.assert_allclose(J_y, [[L1]], rtol=0, atol=1e-15)


def test_lean_path_refuses_and_acts_at_the_threshold_like_the_expression_path():
    """The condition number of Lambda_y^-1 is first bounded (|S^-1| |J_y| |J_y^-1| |S|), the
    exact figure computed only above the threshold: thresholds just below and above the exact
    figure (numpy, from the plant) give the expression path's decisions."""
    from pydrake.autodiffutils import ExtractValue

    mech = get_mechanism("suspended_platform")
    plant = make_plant(mech)
    context = plant.CreateDefaultContext()
    x_ref = np.zeros(10)
    for x in (
        np.array([0.3, 1.2, 0.2, -0.4, 0.5, 0.1, -0.2, 0.3, 0.0, 0.1]),
        np.array([-0.2, 0.1, 2.0, 0.3, -0.1, 0.0, 0.4, -1.0, 0.2, 0.0]),
    ):
        plant.SetPositionsAndVelocities(context, x)
        A = (np.linalg.inv(plant.CalcMassMatrix(context)) @ calc_wrench_jacobian(plant, context, mech).T)[:3]
        exact = np.abs(A).sum(axis=0).max() * np.abs(np.linalg.inv(A)).sum(axis=0).max()
        assert exact > 10.0
        for factor in (1 - 1e-9, 1 + 1e-9):
            params = PflControllerParams(max_condition_number=exact * factor)
            controller, ad = PflController(mech.name, params), PflController(mech.name, params).ToAutoDiffXd()
            if factor < 1:
                with pytest.raises(IllConditionedError, match=r"Lambda_y\^-1 .*condition number"):
                    controller.CalcWrench(x, x_ref)
                with pytest.raises(IllConditionedError, match=r"Lambda_y\^-1 .*condition number"):
                    ad.CalcWrench(x.astype(object), x_ref.astype(object))
            else:
                u = controller.CalcWrench(x, x_ref)
                expected = ExtractValue(ad.CalcWrench(x.astype(object), x_ref.astype(object))).ravel()
                assert np.abs(u - expected).max() < 1e-12 * np.abs(expected).max()


@pytest.mark.parametrize("mode", ["pfl_s", "pfl_c"])
@pytest.mark.parametrize("compensation", [True, False])
def test_compiled_kernel_equals_the_python_lean_path(mode, compensation):
    """The compiled kernel (numba) does the Python lean path's operations in the same order:
    the same wrench to the last bit or two, over the whole circle of yaw (wrapped errors)."""
    from drake_pfl.systems import pfl_controller

    if pfl_controller.compiled_kernel_3_2() is None:
        pytest.skip("numba not installed")
    controller = PflController("suspended_platform", PflControllerParams(mode=mode, compensation=compensation))
    assert not controller.evaluates_compiled()  # short runs stay in Python
    assert controller.use_compiled_kernel() and controller.evaluates_compiled()
    assert controller.evaluates_chain_model()
    chain = controller._chain
    controller._chain = None  # the kernel on the plant's M and h, as the Python path has them
    worst = 0.0
    for x, x_ref in random_states(5, 500, seed=5 + len(mode) + compensation):
        x[2] = x[2] * 3.0  # yaw errors beyond pi: wrapped
        u = controller.CalcWrench(x, x_ref)
        expected = controller._calc_wrench_python(x, x_ref)
        worst = max(worst, np.abs(u - expected).max() / np.abs(expected).max())
    assert worst < 1e-15
    # On the compiled chain model's M and h (as shipped): their rounding only, through the law.
    controller._chain = chain
    worst = 0.0
    for x, x_ref in random_states(5, 500, seed=7 + len(mode) + compensation):
        u = controller.CalcWrench(x, x_ref)
        expected = controller._calc_wrench_python(x, x_ref)
        worst = max(worst, np.abs(u - expected).max() / np.abs(expected).max())
    assert worst < 1e-12


def test_controller_chain_model_equals_the_plant_with_and_without_a_base_acceleration():
    """The compiled chain model's M and h = C qdot - tau_g equal the plant's over random states;
    with a base acceleration a_W fed (a crane), its h in the field g - a_W equals the plant's
    h - tau_a (base_acceleration_generalized_forces), and the compiled path's wrench the Python
    path's on the plant."""
    from drake_pfl.systems import pfl_controller
    from drake_pfl.systems.crane import base_acceleration_generalized_forces

    if pfl_controller.compiled_kernel_3_2() is None:
        pytest.skip("numba not installed")
    controller = PflController("suspended_platform", PflControllerParams())
    assert controller.use_compiled_kernel() and controller.evaluates_chain_model()
    chain, plant, context = controller._chain, controller._plant, controller._plant_context
    rng = np.random.default_rng(33)
    for x, _ in random_states(5, 50, seed=31):
        plant.SetPositionsAndVelocities(context, x)
        M = plant.CalcMassMatrix(context)
        h = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
        M_chain, h_chain = chain.mass_and_bias(x)
        assert np.abs(M_chain - M).max() < 1e-13 * np.abs(M).max()
        assert np.abs(h_chain - h).max() < 1e-13 * (1.0 + np.abs(h).max())
        a_W = rng.uniform(-5.0, 5.0, 3)
        h_moving = h - base_acceleration_generalized_forces(plant, context, a_W)
        M_chain, h_chain = chain.mass_and_bias(x, chain.g_W - a_W)
        assert np.abs(M_chain - M).max() < 1e-13 * np.abs(M).max()
        assert np.abs(h_chain - h_moving).max() < 1e-13 * (1.0 + np.abs(h_moving).max())
        assert np.abs(h_moving - h).max() > 0.1  # the acceleration matters
    calls = []
    mass_and_bias = chain.mass_and_bias
    chain.mass_and_bias = lambda x, *g, out=None: calls.append((g, out)) or mass_and_bias(x, *g, out=out)
    for x, x_ref in random_states(5, 5, seed=32):
        a_W = rng.uniform(-3.0, 3.0, 3)
        u_crane = controller._calc_wrench_compiled(x, x_ref, a_W)
        np.testing.assert_allclose(u_crane, controller._calc_wrench_python(x, x_ref, a_W), rtol=1e-11, atol=1e-9)
        (g,), out = calls[-1]
        assert np.allclose(g, chain.g_W - a_W) and out is None
    u = controller._calc_wrench_compiled(x, x_ref)  # no base acceleration: the kept buffers
    assert calls[-1] == ((), controller._mass_bias_out)
    np.testing.assert_allclose(u, controller._calc_wrench_python(x, x_ref), rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("mode", ["pfl_s", "pfl_c"])
@pytest.mark.parametrize("compensation", [True, False])
def test_compiled_path_on_kept_buffers_equals_fresh_arrays_and_is_the_sampled_update(mode, compensation):
    """Without a base acceleration the compiled path writes the chain model's M and h into
    buffers it keeps (no new arrays per sample): the same wrench to the bit as the kernel on
    `mass_and_bias`'s fresh arrays, with no second compiled specialization of the kernel (M.T:
    the column-major layout it was compiled for). A refusal of a finite state goes to the Python
    path, which raises. The periodic update takes this path, unless a base acceleration is fed."""
    from drake_pfl.systems import pfl_controller

    kernel = pfl_controller.compiled_kernel_3_2()
    if kernel is None:
        pytest.skip("numba not installed")
    params = PflControllerParams(mode=mode, compensation=compensation)
    controller = PflController("suspended_platform", params, period=1e-3, has_base_acceleration=True)
    assert controller.use_compiled_kernel() and controller.evaluates_chain_model()
    assert controller._chain.mass_and_bias(np.zeros(10), out=controller._mass_bias_out)[0].flags.f_contiguous
    signatures = len(kernel.signatures)
    chain = controller._chain
    position, jacobian, gains, wrap, coupling, max_cond = controller._compiled_args
    for x, x_ref in random_states(5, 200, seed=41 + len(mode) + compensation):
        x[2] = x[2] * 3.0  # wrapped yaw errors too
        M, h = chain.mass_and_bias(x)
        expected = np.full(3, np.nan)
        assert kernel(M, h if compensation else np.zeros(5), x, x_ref, x.item(position), jacobian, gains,
                      wrap, coupling, max_cond, expected)  # fmt: skip
        np.testing.assert_array_equal(controller._calc_wrench_compiled(x, x_ref), expected)
        out = np.full(3, np.nan)
        assert controller._calc_wrench_compiled(x, x_ref, out=out) is out
        np.testing.assert_array_equal(out, expected)
    assert len(kernel.signatures) == signatures
    strict = PflController("suspended_platform", dataclasses.replace(params, max_condition_number=1.0), period=1e-3)
    assert strict.use_compiled_kernel() and strict.evaluates_chain_model()
    with pytest.raises(pfl_controller.IllConditionedError, match="condition number"):
        strict._calc_wrench_compiled(x, x_ref)  # finite, refused by the kernel: the Python path decides
    context = controller.CreateDefaultContext()
    controller.get_state_input_port().FixValue(context, x)
    controller.get_reference_input_port().FixValue(context, x_ref)
    assert controller._sample is not None  # the update's one call (test below); here its parts
    controller._sample = None
    calls = []
    compiled_path = controller._calc_wrench_compiled
    controller._calc_wrench_compiled = lambda *a, **k: calls.append((a, k)) or compiled_path(*a, **k)
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context).value(0)
    ((args, kwargs),) = calls
    assert len(args) == 2 and set(kwargs) == {"out"}  # (x, x_ref): no base acceleration, into the new state
    np.testing.assert_array_equal(updated, compiled_path(x, x_ref))
    # A kernel that refuses after writing into the state's vector: the Python path's wrench is
    # the new state.
    controller._calc_wrench_compiled = compiled_path

    def refusing(*args):
        args[-1][:] = np.nan
        return False

    controller._compiled = refusing
    controller.get_state_input_port().FixValue(context, x)  # out of date: the update is cached
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context).value(0)
    np.testing.assert_array_equal(updated, controller._calc_wrench_python(x, x_ref))
    controller._compiled = kernel
    controller._calc_wrench_compiled = lambda *a, **k: calls.append((a, k)) or compiled_path(*a, **k)
    a_W = np.array([0.5, -1.0, 0.2])
    controller.get_base_acceleration_input_port().FixValue(context, a_W)
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context).value(0)
    assert len(calls) == 2 and np.array_equal(calls[1][0][2], a_W)  # through CalcWrench, with a_W
    np.testing.assert_array_equal(updated, compiled_path(x, x_ref, a_W))


@pytest.mark.parametrize("thrusters", [None, "four", "eight"])
@pytest.mark.parametrize("mode, compensation", [("pfl_c", True), ("pfl_s", False)])
def test_sample_kernel_is_the_update_and_equals_its_parts(thrusters, mode, compensation, monkeypatch):
    """The sampled update's common case in one compiled call (`_sample_kernel`): the new wrench
    and thrust commands equal, to the bit, its parts called one by one (the compiled path on the
    kept buffers, then the allocation's float path), at 200 random states; with no second
    compiled specialization. Four thrusters' closed form is in the call; eight (a QP) stay the
    allocation's. A state the law refuses and a state that is not finite go to the Python path,
    which raises as before; a sample kernel that differs from its parts (a stale cache) is not
    taken up."""
    from drake_pfl.systems import pfl_controller
    from drake_pfl.systems.thrusters import eight_thrusters, four_thrusters

    kernel = pfl_controller.compiled_sample_kernel()
    if kernel is None:
        pytest.skip("numba not installed")
    config = {None: None, "four": four_thrusters, "eight": eight_thrusters}[thrusters]
    params = PflControllerParams(mode=mode, compensation=compensation)
    make = lambda p: PflController("suspended_platform", p, period=1e-3, thrusters=config and config())  # noqa: E731
    controller = make(params)
    allocation = controller.get_thrust_allocation()
    assert allocation is None or allocation.compiled_kernel_arguments() is None  # not taken up yet
    assert controller.use_compiled_kernel() and controller._sample is not None
    assert allocation is None or (allocation.compiled_kernel_arguments() is not None) == (thrusters == "four")
    assert (controller._sample[5] is not None) == (thrusters == "four")  # the thrusts in the call
    signatures = len(kernel.signatures)
    calls = []
    kept = controller._sample
    controller._sample = (lambda *args: calls.append(1) or kept[0](*args), *kept[1:])
    context = controller.CreateDefaultContext()
    for x, x_ref in random_states(5, 200, seed=7 + len(mode) + 3 * len(thrusters or "")):
        x[2] = x[2] * 3.0  # wrapped yaw errors too
        controller.get_state_input_port().FixValue(context, x)
        controller.get_reference_input_port().FixValue(context, x_ref)
        updated = controller.EvalUniquePeriodicDiscreteUpdate(context)
        expected = controller._calc_wrench_compiled(x, x_ref)
        np.testing.assert_array_equal(updated.value(0), expected)
        if allocation is not None:
            np.testing.assert_array_equal(updated.value(1), allocation.CalcThrustCommandFloats(expected, x))
    assert len(kernel.signatures) == signatures and len(calls) == 200  # one call per update
    # One specialization in all: the state read-only, as the update passes it and the warm-up
    # and the take-up's check compile and verify it.
    assert len(kernel.signatures) == 1 and not kernel.signatures[0][0].mutable
    singular = np.zeros(10)
    singular[1] = np.pi / 2  # q2 = pi/2: the q1 and q3 axes align
    controller.get_state_input_port().FixValue(context, singular)
    with pytest.raises(pfl_controller.IllConditionedError, match="ill-conditioned"):
        controller.EvalUniquePeriodicDiscreteUpdate(context)  # refused by the kernel: the Python path decides
    x[3] = np.nan
    controller.get_state_input_port().FixValue(context, x)
    with pytest.raises(pfl_controller.ControllerError, match="non-finite state"):
        controller.EvalUniquePeriodicDiscreteUpdate(context)
    # A controller whose law refuses everywhere cannot check the kernel: it calls the parts.
    strict = make(dataclasses.replace(params, max_condition_number=1.0))
    assert strict.use_compiled_kernel() and strict._sample is None and strict.evaluates_chain_model()
    # A sample kernel whose floats are not its parts' (what a stale numba cache would give).
    stale = make(params)
    real = pfl_controller.compiled_sample_kernel

    def off_by_a_bit(*args):
        ok = real()(*args)
        args[6][0] = np.nextafter(args[6][0], np.inf)  # u
        return ok

    monkeypatch.setattr(pfl_controller, "compiled_sample_kernel", lambda: off_by_a_bit)
    with pytest.warns(UserWarning, match="differs from its parts"):
        assert stale.use_compiled_kernel()
    assert stale._sample is None and stale.evaluates_chain_model()  # the parts, one by one
    if thrusters != "four":
        return
    # Kernels wrong in one branch of the parts only (what an edit of that branch leaves in a stale
    # cache): the take-up's states reach each one, with the simulation and the experiment gains.
    branches = {
        "exact allocation": lambda x, x_ref, floats, u: np.abs(x - x_ref).max() < 0.05,
        "torque clamp": lambda x, x_ref, floats, u: abs(u[2]) > floats[pfl_controller._SF_TAU_HIGH],
        "yaw wrap": lambda x, x_ref, floats, u: abs(x[2] - x_ref[2]) > np.pi,
    }
    for branch, taken in branches.items():
        experiment = dict(Kpy=[18, 18, 0.35], Kdy=[13, 13, 0.15], Kpc=[6, 6], Kdc=[0.25, 0.25])  # Fig. 10a's
        for gains in (params, dataclasses.replace(params, **experiment)):

            def wrong_there(x, x_ref, floats, ints, M, h, u, f, taken=taken):
                ok = real()(x, x_ref, floats, ints, M, h, u, f)
                if ok and taken(x, x_ref, floats, u):
                    f[0] = np.nextafter(f[0], np.inf)
                return ok

            monkeypatch.setattr(pfl_controller, "compiled_sample_kernel", lambda: wrong_there)
            stale = make(gains)
            with pytest.warns(UserWarning, match="differs from its parts"):
                assert stale.use_compiled_kernel()
            assert stale._sample is None, branch


def test_without_numba_the_lean_path_stays_in_python(monkeypatch):
    from drake_pfl.systems import pfl_controller

    monkeypatch.setattr(pfl_controller, "_COMPILED", {})
    monkeypatch.setenv("DRAKE_PFL_NO_NUMBA", "1")
    controller = PflController("suspended_platform", PflControllerParams())
    assert controller.evaluates_lean() and not controller.use_compiled_kernel()
    ad = controller.ToAutoDiffXd()
    for x, x_ref in random_states(5, 20, seed=21):
        expected = autodiff_values(ad, x, x_ref)
        assert np.abs(controller.CalcWrench(x, x_ref) - expected).max() < 1e-12 * np.abs(expected).max()


def test_compiled_kernel_is_taken_up_after_the_warm_up_calls(monkeypatch):
    from drake_pfl.systems import pfl_controller

    if pfl_controller.compiled_kernel_3_2() is None:
        pytest.skip("numba not installed")
    monkeypatch.setattr(pfl_controller, "COMPILE_AFTER_CALLS", 3)
    controller = PflController("suspended_platform", PflControllerParams())
    reference = PflController("suspended_platform", PflControllerParams())
    for k, (x, x_ref) in enumerate(random_states(5, 6, seed=2)):
        assert controller.evaluates_compiled() == (k >= 3)
        u, expected = controller.CalcWrench(x, x_ref), reference._calc_wrench_python(x, x_ref)
        if not controller.evaluates_compiled():  # the Python path itself (the third call takes it up)
            np.testing.assert_array_equal(u, expected)
        else:  # the kernel on the compiled chain model's M and h: their rounding
            np.testing.assert_allclose(u, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    assert not PflController("planar_double_pendulum", PflControllerParams()).use_compiled_kernel()


def test_a_kernel_that_fails_to_compile_leaves_the_python_path(monkeypatch):
    from drake_pfl.systems import pfl_controller

    numba = pytest.importorskip("numba")

    def broken(*args, **kwargs):
        def decorate(fn):
            def fail(*a):
                raise RuntimeError("cannot cache function: no locator available")

            return fail

        return decorate

    monkeypatch.setattr(pfl_controller, "_COMPILED", {})
    monkeypatch.setattr(numba, "njit", broken)
    with pytest.warns(UserWarning, match="compiled kernel is not available .*no locator"):
        assert pfl_controller.compiled_kernel_3_2() is None
    controller = PflController("suspended_platform", PflControllerParams())
    assert not controller.use_compiled_kernel()
    x, x_ref = next(random_states(5, 1, seed=1))
    np.testing.assert_array_equal(controller.CalcWrench(x, x_ref), controller._calc_wrench_python(x, x_ref))


# The built-in hold.
def build_held_loop(scenario, *, own_hold: bool):
    """plant + actuation + controller(period), or the same with the controller unheld
    behind a ZeroOrderHold(period); returns (diagram, plant)."""
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

    from drake_pfl.model import add_mechanism
    from drake_pfl.systems.platform_actuation import MakePlatformActuation

    mechanism = scenario.mechanism
    period = 1.0 / scenario.controller.rate_hz
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, mechanism)
    plant.Finalize()
    actuation = builder.AddSystem(MakePlatformActuation(plant, mechanism))
    builder.Connect(plant.get_body_poses_output_port(), actuation.GetInputPort("body_poses"))
    builder.Connect(actuation.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    controller = builder.AddNamedSystem(
        "pfl_controller",
        PflController(scenario.model, scenario.controller, period=period if own_hold else None),
    )
    reference = builder.AddNamedSystem("reference", ConstantVectorSource(scenario.x_ref()))
    builder.Connect(reference.get_output_port(), controller.get_reference_input_port())
    builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
    wrench = controller.get_wrench_output_port()
    if not own_hold:
        zoh = builder.AddNamedSystem("wrench_zoh", ZeroOrderHold(period, mechanism.num_outputs))
        builder.Connect(wrench, zoh.get_input_port())
        wrench = zoh.get_output_port()
    builder.Connect(wrench, actuation.GetInputPort("wrench"))
    return builder.Build(), plant


def test_own_hold_gives_the_trajectory_of_a_zero_order_hold():
    from pathlib import Path

    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from drake_pfl.scenario import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parent.parent / "diagrams" / "case_a.yaml")
    runs = []
    for own_hold in (True, False):
        diagram, plant = build_held_loop(scenario, own_hold=own_hold)
        context = diagram.CreateDefaultContext()
        plant.SetPositions(plant.GetMyContextFromRoot(context), scenario.q0())
        simulator = Simulator(diagram, context)
        ApplySimulatorConfig(scenario.simulator, simulator)
        states = []
        for t in np.arange(1, 11) * 0.1:  # 1 s of case A
            simulator.AdvanceTo(t)
            states.append(plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(context)))
        runs.append(np.array(states))
    held, zoh = runs
    assert np.abs(held[:, :5] - zoh[:, :5]).max() < 1e-12
    assert np.abs(held[:, 5:] - zoh[:, 5:]).max() < 1e-10
    assert np.abs(held[-1, :5] - held[0, :5]).max() > 1e-2  # the loop did move


def test_held_wrench_is_state_zero_at_first_and_updated_at_the_sample():
    period = 2e-3
    controller = PflController("suspended_platform", PflControllerParams(), period=period)
    assert controller.period() == period
    assert not controller.HasDirectFeedthrough(
        controller.get_state_input_port().get_index(), controller.get_wrench_output_port().get_index()
    )
    context = controller.CreateDefaultContext()
    x = np.linspace(-0.5, 0.5, 10)
    controller.get_state_input_port().FixValue(context, x)
    controller.get_reference_input_port().FixValue(context, np.zeros(10))
    np.testing.assert_array_equal(controller.get_wrench_output_port().Eval(context), np.zeros(3))
    attribute = controller.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attribute.period_sec(), attribute.offset_sec()) == (period, 0.0)
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()
    np.testing.assert_array_equal(updated, controller.CalcWrench(x, np.zeros(10)))
    assert np.abs(updated).min() > 1.0  # a real wrench, not the initial zeros
    context.SetDiscreteState(updated)
    np.testing.assert_array_equal(controller.get_wrench_output_port().Eval(context), updated)


def test_autodiff_copy_carries_the_period():
    controller = PflController("planar_double_pendulum", PflControllerParams(), period=1e-3)
    ad = controller.ToAutoDiffXd()
    assert ad.period() == 1e-3 and ad.num_discrete_state_groups() == 1
    unheld = PflController("planar_double_pendulum", PflControllerParams())
    assert unheld.period() is None and unheld.ToAutoDiffXd().num_discrete_state_groups() == 0


@pytest.mark.parametrize("period", [0.0, -1e-3, float("nan")])
def test_bad_period_is_rejected(period):
    with pytest.raises(ValueError, match="period must be positive and finite"):
        PflController("planar_double_pendulum", PflControllerParams(), period=period)


def test_the_base_acceleration_input_exists_only_when_asked_for():
    """As Drake's InverseDynamicsController declares its reference acceleration: without
    has_base_acceleration the controller has its two inputs only and the getter says how to get
    the third; with it, an unconnected input is zero (the same held wrench to the bit) and a fed
    one changes the wrench; the AutoDiffXd copy (Linearize) keeps the port; the builder declares
    it for a crane with feed_forward only."""
    from pydrake.systems.framework import DiagramBuilder

    from drake_pfl.builder import AddPflController
    from drake_pfl.scenario import load_scenario

    params = PflControllerParams(mode="pfl_c")
    plain = PflController("suspended_platform", params, period=1e-3)
    fed = PflController("suspended_platform", params, period=1e-3, has_base_acceleration=True)
    assert plain.num_input_ports() == 2 and fed.num_input_ports() == 3
    with pytest.raises(RuntimeError, match=r"no base_acceleration_W input port; construct it with has_base_acce"):
        plain.get_base_acceleration_input_port()
    assert fed.get_base_acceleration_input_port().get_name() == "base_acceleration_W"
    x = np.concatenate(([0.1, -0.2, 0.3, 0.05, -0.1], np.full(5, 0.2)))
    updates = []
    for controller in (plain, fed):
        context = controller.CreateDefaultContext()
        controller.get_state_input_port().FixValue(context, x)
        controller.get_reference_input_port().FixValue(context, np.zeros(10))
        updates.append(controller.EvalUniquePeriodicDiscreteUpdate(context).value(0).copy())
    np.testing.assert_array_equal(updates[0], updates[1])  # unconnected: zero
    fed.get_base_acceleration_input_port().FixValue(context, [0.5, -1.0, 0.0])
    assert np.abs(fed.EvalUniquePeriodicDiscreteUpdate(context).value(0) - updates[1]).max() > 1e-3
    assert fed.ToAutoDiffXd().num_input_ports() == 3 and plain.ToAutoDiffXd().num_input_ports() == 2
    for name, feed_forward in (("crane_pfl_c", False), ("crane_pfl_c_feed_forward", True)):
        scenario = load_scenario(name)
        assert scenario.crane.feed_forward is feed_forward
        block = AddPflController(DiagramBuilder(), scenario)
        assert block.controller.num_input_ports() == (3 if feed_forward else 2)


def test_a_constant_reference_is_held_by_the_controller_without_a_port(monkeypatch):
    """Constructed with a constant reference, the controller has the state input only (the
    getter says why), and its sampled update gives the port-fed controller's held wrench and
    thrust commands to the bit, on the Python path and on the compiled one; its AutoDiffXd copy
    (Linearize) holds the same reference; a reference of the wrong size or not finite is
    refused, naming it. Its `reference` output reports the held set point (never recomputed:
    it depends on nothing); a port-fed controller has none (the getter says why). The builder
    holds the scenario's set point for a constant reference only: not for a moving one, nor with
    play's offset input; a held set point is the station's `reference` output, with no source
    system of its own."""
    from pydrake.systems.framework import DiagramBuilder

    from drake_pfl.builder import AddSuspendedPlatform
    from drake_pfl.scenario import load_scenario
    from drake_pfl.systems import pfl_controller
    from drake_pfl.systems.thrusters import four_thrusters

    params = PflControllerParams(mode="pfl_c")
    x_ref = np.concatenate(([0.05, -0.1, 0.2, 0.0, 0.0], np.zeros(5)))
    options = dict(period=1e-3, thrusters=four_thrusters())
    held = PflController("suspended_platform", params, reference=x_ref, **options)
    fed = PflController("suspended_platform", params, **options)
    assert held.num_input_ports() == 1 and fed.num_input_ports() == 2
    assert held.ToAutoDiffXd().num_input_ports() == 1
    np.testing.assert_array_equal(held.constant_reference(), x_ref)
    assert fed.constant_reference() is None
    with pytest.raises(RuntimeError, match=r"no reference input port; it holds the constant reference"):
        held.get_reference_input_port()
    with pytest.raises(RuntimeError, match=r"no reference output port; it reads its reference input"):
        fed.get_reference_output_port()
    for system in (held, held.ToAutoDiffXd()):
        port = system.get_reference_output_port()
        assert port.get_name() == "reference" and system.num_output_ports() == fed.num_output_ports() + 1
        assert port.get_index() == system.num_output_ports() - 1  # after `wrench` (output 0) and the rest
        assert system.get_wrench_output_port().get_index() == 0
        context = system.CreateDefaultContext()
        value = port.Eval(context)
        assert [getattr(v, "value", lambda v=v: v)() for v in value] == x_ref.tolist()
    # Depends on nothing: a new time, state or wrench does not recompute it.
    calls = []
    calc = type(held)._CalcHeldReference
    monkeypatch.setattr(type(held), "_CalcHeldReference", lambda self, c, out: calls.append(1) or calc(self, c, out))
    counted = PflController("suspended_platform", params, reference=x_ref, **options)
    context = counted.CreateDefaultContext()
    for t, x in enumerate(x for x, _ in random_states(5, 3, seed=3)):
        context.SetTime(float(t))
        counted.get_state_input_port().FixValue(context, x)
        context.SetDiscreteState(0, x[:3])
        np.testing.assert_array_equal(counted.get_reference_output_port().Eval(context), x_ref)
    assert len(calls) == 1
    for bad in (x_ref[:5], np.where(np.arange(10) == 3, np.nan, x_ref)):
        with pytest.raises(ValueError, match=r"reference must be 10 finite numbers"):
            PflController("suspended_platform", params, reference=bad)

    def updates(controller, x):
        context = controller.CreateDefaultContext()
        controller.get_state_input_port().FixValue(context, x)
        if controller.constant_reference() is None:
            controller.get_reference_input_port().FixValue(context, x_ref)
        values = controller.EvalUniquePeriodicDiscreteUpdate(context)
        return [values.value(i).copy() for i in range(values.num_groups())]

    states = [x for x, _ in random_states(5, 4, seed=11)]
    for compiled_path in (False, True):
        if compiled_path:
            held.use_compiled_kernel(), fed.use_compiled_kernel()
            if pfl_controller.compiled_kernel_3_2() is None:
                break  # no numba: the Python path above is the one there is
            assert held.evaluates_compiled() and fed.evaluates_compiled()
        for x in states:
            for a, b in zip(updates(held, x), updates(fed, x)):
                np.testing.assert_array_equal(a, b)
    ad_held, ad_fed = held.ToAutoDiffXd(), fed.ToAutoDiffXd()
    for a, b in zip(updates(ad_held, states[0]), updates(ad_fed, states[0])):
        assert [v.value() for v in a] == [v.value() for v in b]

    def reads_a_reference(name, **options):
        builder = DiagramBuilder()
        ports = AddSuspendedPlatform(builder, load_scenario(name), **options)
        diagram = builder.Build()
        controller = diagram.GetSubsystemByName("pfl_controller_pfl_c" if options else "pfl_controller")
        reads = controller.HasInputPort("reference")
        # The station's reference: the `reference` source's for a port-fed controller, else the
        # controller's own output (and no source in the diagram).
        assert diagram.HasSubsystemNamed("reference") == reads
        exported = ports.outputs["reference"]
        assert (exported.get_system() is controller) == (not reads)
        if not reads:
            value = exported.Eval(exported.get_system().GetMyContextFromRoot(diagram.CreateDefaultContext()))
            np.testing.assert_array_equal(value, load_scenario(name).x_ref())
        return reads

    assert not reads_a_reference("case_a")
    assert reads_a_reference("tracking")  # a sinusoid added: the reference input
    assert not reads_a_reference("crane_pfl_c")  # the trolley moves, the set point does not
    assert reads_a_reference("crane_shaped_pfl_c_thrusters")  # the plumb set point moves
    assert reads_a_reference("case_a", interactive=True)  # play's sliders add an offset


def test_a_stretch_long_enough_takes_the_kernels_up_at_its_start(monkeypatch):
    """`advance` takes up, at the start of the stretch it runs, every kernel whose countdown
    would run out within it (`take_up_kernels`: one call per controller sample; it names the
    systems that run compiled, taken up now or before), so that such a stretch runs them from its
    first sample; a shorter stretch leaves them to their countdowns, and a countdown set longer
    (to keep a path uncompiled) is left alone."""
    from drake_pfl.scenario import load_scenario
    from drake_pfl.studies.simulate import advance, build_run, take_up_kernels
    from drake_pfl.systems import compiled, pfl_controller, state_estimator

    if pfl_controller.compiled_kernel_3_2() is None or state_estimator.compiled_ekf_kernel() is None:
        pytest.skip("numba not installed")
    scenario = load_scenario("case_a_estimated")
    period = 1.0 / scenario.controller.rate_hz
    samples = compiled.COMPILE_AFTER_CALLS

    def systems(run):
        return [run.root.GetSubsystemByName(name) for name in ("pfl_controller", "state_estimator")]

    run = build_run(scenario)
    assert take_up_kernels(run, (samples - 1) * period) == []
    assert not any(system.evaluates_compiled() for system in systems(run))
    assert take_up_kernels(run, samples * period) == ["pfl_controller", "state_estimator"]
    assert all(s.evaluates_compiled() and s.kernel_countdown() is None for s in systems(run))
    assert take_up_kernels(run, 30.0) == ["pfl_controller", "state_estimator"]  # taken before: still named

    run = build_run(scenario)
    advance(run, 10 * period)  # a short stretch: the countdowns count
    controller, estimator = systems(run)
    assert not controller.evaluates_compiled() and 0 < controller.kernel_countdown().left < samples
    taken_at = []  # the time of each take-up: at the long stretch's start, not when the countdown runs out
    for system in (controller, estimator):
        take_up = system.use_compiled_kernel
        system.use_compiled_kernel = lambda take_up=take_up: taken_at.append(run.context.get_time()) or take_up()
    assert advance(run, 10 * period + samples * period).outcome == "completed"
    assert controller.evaluates_compiled() and estimator.evaluates_compiled()
    assert taken_at == [pytest.approx(10 * period, abs=1e-12)] * 2

    monkeypatch.setattr(state_estimator, "COMPILE_AFTER_SAMPLES", 10**9)
    run = build_run(scenario)
    assert take_up_kernels(run, 30.0) == ["pfl_controller"]
    assert not systems(run)[1].evaluates_compiled()


@pytest.mark.parametrize("compiled_path", [False, True])
def test_with_a_divergence_velocity_the_update_ends_the_simulation_at_a_divergent_state(compiled_path):
    """PflController(divergence_velocity=): its sampled update tests the state it is given by the
    run's divergence rule (`checks.divergence_reason`) and ends the simulation there, with the
    reason (EventStatus.ReachedTermination), on the Python path and on the compiled sample
    kernel's (a joint speed past the bound either way, a state that is not finite); within the
    bound it acts as without one, to the bit; its AutoDiffXd copy keeps the bound; without a
    period or with a bound that is not positive it is refused, naming it."""
    from pydrake.systems.analysis import Simulator, SimulatorStatus

    from drake_pfl.checks import divergence_reason
    from drake_pfl.systems import pfl_controller
    from drake_pfl.systems.thrusters import four_thrusters

    if compiled_path and pfl_controller.compiled_sample_kernel() is None:
        pytest.skip("numba not installed")
    params, v_max = PflControllerParams(mode="pfl_c"), 3.0
    options = dict(period=1e-3, thrusters=four_thrusters())
    watched = PflController("suspended_platform", params, divergence_velocity=v_max, **options)
    plain = PflController("suspended_platform", params, **options)
    assert watched.divergence_velocity() == v_max and plain.divergence_velocity() is None
    assert watched.ToAutoDiffXd().divergence_velocity() == v_max
    if compiled_path:
        assert watched.use_compiled_kernel() and plain.use_compiled_kernel() and watched._sample is not None
    for bad, period in ((0.0, 1e-3), (-1.0, 1e-3), (float("nan"), 1e-3), (v_max, None)):
        with pytest.raises(ValueError, match=r"divergence_velocity needs a period .* must be positive"):
            PflController("suspended_platform", params, period=period, divergence_velocity=bad)

    def run(controller, x, x_ref):
        simulator = Simulator(controller)
        context = simulator.get_mutable_context()
        controller.get_state_input_port().FixValue(context, x)
        controller.get_reference_input_port().FixValue(context, x_ref)
        status = simulator.AdvanceTo(0.0025)
        return status, context.get_time(), [context.get_discrete_state(i).value().copy() for i in range(2)]

    rng = np.random.default_rng(12)
    for x, x_ref in random_states(5, 6, seed=13):
        x[5:] = rng.uniform(-0.9, 0.9, 5) * v_max  # within the bound
        (a, t_a, held_a), (b, t_b, held_b) = run(watched, x, x_ref), run(plain, x, x_ref)
        assert a.reason() == b.reason() == SimulatorStatus.ReturnReason.kReachedBoundaryTime and t_a == t_b
        for u, w in zip(held_a, held_b):
            np.testing.assert_array_equal(u, w)
        for i, value in ((5 + rng.integers(5), 1.01 * v_max), (5 + rng.integers(5), -1.01 * v_max), (2, np.nan)):
            bad = x.copy()
            bad[i] = value
            status, t, _ = run(watched, bad, x_ref)
            assert status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition and t == 0.0
            assert status.FormatMessage().endswith(f'"diverged: {divergence_reason(bad, 0.0, v_max, 5)}"')
            if np.isnan(value):  # without the bound: refused, as before
                with pytest.raises(pfl_controller.ControllerError, match="non-finite state"):
                    run(plain, bad, x_ref)
            else:  # without the bound: acted on
                assert run(plain, bad, x_ref)[0].reason() == SimulatorStatus.ReturnReason.kReachedBoundaryTime
