"""The claims `reproduce` checks, as data: for each scenario which claims apply
(`CLAIMS_BY_SCENARIO`), and for each claim a function from the scenario's results to rows.

Every row has `ours`, `paper` (text), the numbers behind them where both are numbers
(`ours_value`, `paper_value`, `relative_difference`, each a number or a mapping joint -> number),
a stated `tolerance` and a `verdict`, one of `VERDICTS`:

- `matches` / `differs`: the claim is judged against its tolerance. A `differs` row says `why`
  where the reason is known and names the run's files that show it (`evidence`, relative to the
  report's folder).
- `no paper number`: the paper states the claim only in words or not at all; `checked` says what
  was measured instead (nothing is judged).

`match` (True, False, None) is the verdict for older readers. Rows with `full_duration` need the
scenario's whole run (a settling time, a wind window): `reproduce --quick` leaves them out.
"""

import numpy as np

from drake_pfl.model import WRENCH_FRAME, make_plant
from drake_pfl.studies.reproduce import paper

MATCHES, DIFFERS, NO_PAPER_NUMBER = "matches", "differs", "no paper number"
VERDICTS = (MATCHES, DIFFERS, NO_PAPER_NUMBER)

# Tolerances of the verdicts.
AXIS_TOL = 1e-6  # |Re s| of a pole "on the imaginary axis" [1/s]
CONVERGED_TOL = 1e-3  # |q - q*| at the end of a run that "converges" [rad]
OSCILLATING_MIN = 1e-2  # peak-to-peak of q over the last 5 s of one that "keeps oscillating" [rad]
STABILIZED_TOL = 0.02  # max |q| over the last 5 s of a run that "stabilizes" despite mismatch [rad]
EXPERIMENT_TOL = 5e-3  # max |q| over the last 5 s of an experiment-gain run that "converges" [rad]
WIND_RECOVERY_FRACTION = 0.05  # the error after the wind, relative to the error during it
# Response times against Table II: the paper gives them to 3 significant figures but not the
# reference of its 1 % band; 10 % tells a different transient from rounding and band choice.
RESPONSE_TIME_REL_TOL = 0.10
# The wind's steady-state errors: the paper gives one significant figure (0.009 is 0.0085 to
# 0.0095, 6 %) and no wind force model; 25 % allows for the rounding and a different drag model
# of the same size, not for a different order of magnitude.
WIND_ERROR_REL_TOL = 0.25
# "About 10 s" for the experiment (section V): the slowest joint's response time within 30 %.
EXPERIMENT_RESPONSE_S = 10.0
EXPERIMENT_RESPONSE_REL_TOL = 0.30
# A consistent filter's error lies inside +-2 sigma 95 % of the time; below 90 % is flagged.
CONSISTENCY_MIN = 0.90
MARGIN_FACTORS = np.geomspace(0.01, 1000.0, 11)  # scales of the simulated plant's parameters

# Why a claim differs, where the reason is known (a model or definition the paper does not give).
WHY_RESPONSE_TIME = (
    "not established: the initial state is the paper's (section IV-B), but its band, '1 % of the "
    "steady-state value', cannot be read literally for a steady state of 0; ours is 1 % of the initial "
    "deviation from the final value (drake_pfl/studies/kpis.py), and the peak responses (Table II) "
    "differ too"
)
WHY_WIND = (
    "the paper gives no wind force model (only about 10 knots along +x and +y); ours is quadratic "
    "drag on the platform and the load with assumed areas (scenario wind_heavy_load, "
    "docs/conventions.md section 5.2), so the force, and the error it leaves, differ"
)
WHY_EXPERIMENT = (
    "the experiment's wrench comes from motors with a time constant, which the paper names as why q3 "
    "is slowest; this run applies the wrench exactly (see experiment_*_thrusters for the run on "
    "lagging thrusters)"
)
WHY_ESTIMATOR_MISMATCH = (
    "the filter predicts with the nominal model while the plant is Table I's, and its process noise "
    "does not cover that mismatch, so its covariance is too small"
)


def relative_difference(ours, theirs):
    """(ours - paper) / |paper|, per key for mappings; None where either is not a number."""
    if isinstance(ours, dict) and isinstance(theirs, dict):
        return {k: relative_difference(ours.get(k), v) for k, v in theirs.items()}
    if ours is None or theirs is None or isinstance(ours, (str, dict)) or isinstance(theirs, (str, dict)):
        return None
    ours, theirs = float(ours), float(theirs)
    if not (np.isfinite(ours) and np.isfinite(theirs)) or theirs == 0:
        return None
    return (ours - theirs) / abs(theirs)


def within(ours, theirs, rel_tol) -> bool:
    """Every number of `ours` within `rel_tol` of the paper's, relative to the paper's."""
    d = relative_difference(ours, theirs)
    values = list(d.values()) if isinstance(d, dict) else [d]
    return all(x is not None and abs(x) <= rel_tol for x in values)


def row(
    scenario,
    claim,
    ours,
    fact: paper.PaperFact,
    match,
    tolerance="",
    paper_text=None,
    *,
    ours_value=None,
    paper_value=None,
    why="",
    evidence=(),
    checked="",
    full_duration=False,
) -> dict:
    """One claim. `match` True/False judges it against `tolerance` (which must be stated); None
    leaves it unjudged (`no paper number`), and then `checked` must say what was measured. `why`
    is kept where it differs."""
    if match is None and not checked:
        raise ValueError(f"{claim!r}: a claim without a paper number must say what was checked")
    if match is not None and not tolerance:
        raise ValueError(f"{claim!r}: a judged claim must state its tolerance")
    verdict = NO_PAPER_NUMBER if match is None else (MATCHES if match else DIFFERS)
    return dict(
        scenario=scenario,
        claim=claim,
        ours=ours,
        paper=paper_text if paper_text is not None else str(fact.value),
        where=fact.where,
        ours_value=_plain(ours_value),
        paper_value=_plain(paper_value),
        relative_difference=_plain(relative_difference(ours_value, paper_value)),
        tolerance=tolerance,
        verdict=verdict,
        match=None if match is None else bool(match),
        why=why if verdict == DIFFERS else "",
        evidence=list(evidence),
        checked=checked,
        full_duration=full_duration,
    )


def _plain(x):
    """JSON-ready: floats (NaN and inf as None), mappings of them."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


def verdict_of(c) -> str:
    """A claim's verdict (rows of older reports carry only `match`)."""
    if c.get("verdict") in VERDICTS:
        return c["verdict"]
    return {True: MATCHES, False: DIFFERS, None: NO_PAPER_NUMBER}[c.get("match")]


def count_verdicts(claims) -> dict:
    """verdict -> how many of `claims` have it, for every verdict."""
    return {v: sum(1 for c in claims if verdict_of(c) == v) for v in VERDICTS}


def headline(claims) -> str:
    """'N match, M differ, K have no paper number'."""
    n = count_verdicts(claims)
    return f"{n[MATCHES]} match, {n[DIFFERS]} differ, {n[NO_PAPER_NUMBER]} have no paper number"


def _run_files(name, mode, *files):
    return [f"{name}/{mode}/{f}" for f in files]


def imaginary_axis_poles(poles, tol=AXIS_TOL):
    """Poles with |Re s| <= tol and Im s > 0 (one per conjugate pair)."""
    poles = np.asarray(poles)
    return poles[(np.abs(poles.real) <= tol) & (poles.imag > tol)]


def pole_claims(ctx):
    """The paper's stability claims (section III-C) for one scenario at its equilibrium."""
    name, mechanism, lins = ctx.name, ctx.mechanism, ctx.linearizations
    s, c = lins["pfl_s"], lins["pfl_c"]
    on_axis = imaginary_axis_poles(s.poles)
    others = s.poles[np.abs(s.poles.real) > AXIS_TOL]
    want = mechanism.num_passive  # one pair per swing plane
    evidence = [f"{name}/poles.png", f"{name}/poles.json"]
    max_z = np.abs(c.eigenvalues).max()
    return [
        row(
            name,
            "PFL-S: a pair of poles per swing plane on the imaginary axis, the rest stable",
            f"{len(on_axis)} pair(s) at "
            + ", ".join(f"±{w.imag:.4f}j" for w in on_axis)
            + f"; other poles max Re = {others.real.max():.4g}",
            paper.PFL_S_POLES,
            bool(len(on_axis) == want and others.real.max() < 0),
            tolerance=f"|Re s| <= {AXIS_TOL:g} counts as on the axis",
            paper_text=f"{want} pair(s) on the axis",
            ours_value=len(on_axis),
            paper_value=want,
            evidence=evidence,
        ),
        row(
            name,
            "PFL-C: every pole strictly in the left half plane",
            f"max Re = {c.poles.real.max():.4g} 1/s; 1 kHz loop max |z| = {max_z:.6f}",
            paper.PFL_C_POLES,
            bool(c.poles.real.max() < 0 and max_z < 1),
            tolerance="max Re < 0 and max |z| < 1",
            evidence=evidence,
        ),
    ]


def _tag(r):
    return "" if r.completed else f" ({r.outcome})"


def _response_times(r) -> np.ndarray:
    """Per joint, the response time (1 % band) of a completed run, NaN otherwise."""
    from drake_pfl.studies.kpis import response_time

    n = len(r.scenario.mechanism.joints)
    return response_time(r.t, r.q) if r.completed else np.full(n, np.nan)


def convergence_claims(ctx):
    """Everything converges under PFL-C; under PFL-S the load settles while the cable swings."""
    name, mechanism, results, x_eqs = ctx.name, ctx.mechanism, ctx.results, ctx.equilibria
    n = len(mechanism.joints)
    passive = mechanism.joint_indices(mechanism.passive_joints)
    swing = mechanism.joint_indices([j for j in mechanism.output_joints if j not in mechanism.wrapped_joints])
    c = results["pfl_c"]
    err = np.abs(c.q[-1] - x_eqs["pfl_c"][:n]).max()
    s = results["pfl_s"]
    tail = s.t >= s.t[-1] - 5.0
    p2p = np.ptp(s.q[tail], axis=0)
    settled_c = np.abs(s.q[-1, passive] - x_eqs["pfl_s"][passive]).max()
    return [
        row(
            name,
            "PFL-C: everything converges",
            f"max |q - q*| = {err:.2e} rad at t = {c.t[-1]:.1f} s" + _tag(c),
            paper.PFL_C_CONVERGES,
            bool(c.completed and err < CONVERGED_TOL),
            tolerance=f"max |q - q*| < {CONVERGED_TOL:g} rad at the end",
            evidence=_run_files(name, "pfl_c", "joint_angles.png"),
            full_duration=True,
        ),
        row(
            name,
            "PFL-S: the load joints settle, the swing of cable 1 keeps oscillating",
            f"q_c error {settled_c:.2e} rad; peak-to-peak over the last 5 s of "
            + ", ".join(f"{j} {a:.3g}" for j, a in zip(mechanism.joints, p2p))
            + _tag(s),
            paper.PFL_S_OSCILLATES,
            bool(s.completed and settled_c < CONVERGED_TOL and p2p[swing].min() > OSCILLATING_MIN),
            tolerance=f"q_c error < {CONVERGED_TOL:g} rad, cable swing peak-to-peak > {OSCILLATING_MIN:g} rad",
            evidence=_run_files(name, "pfl_s", "joint_angles.png"),
            full_duration=True,
        ),
    ]


def response_time_claims(ctx):
    """Table II's nominal response time of the load joints (1 % band)."""
    r = ctx.results["pfl_c"]
    rt = dict(zip(ctx.mechanism.joints, _response_times(r).tolist()))
    theirs = {j: x for j, x in paper.RESPONSE_TIME_NOMINAL_S.value.items() if j in rt}
    ours = {j: rt[j] for j in theirs}
    return [
        row(
            ctx.name,
            "PFL-C response time of " + ", ".join(theirs) + " (1 % band), nominal",
            ", ".join("not settled" if np.isnan(ours[j]) else f"{ours[j]:.2f} s" for j in theirs),
            paper.RESPONSE_TIME_NOMINAL_S,
            within(ours, theirs, RESPONSE_TIME_REL_TOL),
            tolerance=f"relative {100 * RESPONSE_TIME_REL_TOL:g} % per joint (3 figures given, the band's "
            "reference not)",
            paper_text=", ".join(f"{theirs[j]} s" for j in theirs),
            ours_value=ours,
            paper_value=theirs,
            why=WHY_RESPONSE_TIME,
            evidence=[*_run_files(ctx.name, "pfl_c", "joint_angles.png"), "table_ii.csv"],
            full_duration=True,
        )
    ]


def force_in_world(result, window) -> np.ndarray:
    """The mean commanded force [Fx, Fy] of `result` over the samples `window`, rotated from the
    yaw-free cable frame C into the world by the plant's own pose of C at each sample."""
    mechanism = result.scenario.mechanism
    plant = make_plant(mechanism)
    context = plant.CreateDefaultContext()
    C = plant.GetFrameByName(WRENCH_FRAME)
    axes = {"fx": 0, "fy": 1}
    f_W = []
    for q, u in zip(result.q[window], result.u[window]):
        plant.SetPositions(context, q)
        f_C = np.zeros(3)
        for component, value in zip(mechanism.wrench_components, u):
            if component in axes:
                f_C[axes[component]] = value
        f_W.append(C.CalcRotationMatrixInWorld(context) @ f_C)
    return np.mean(f_W, axis=0)


def wind_claims(ctx):
    """Section IV-C (Fig. 6): errors while the wind blows, the compensating force, and the
    recovery afterwards; PFL-C."""
    name, mechanism = ctx.name, ctx.mechanism
    r = ctx.results["pfl_c"]
    end = r.scenario.wind.windows[0].end
    during = (r.t > end - 3.0) & (r.t < end)  # the last 3 s of the window: steady state
    expected = {j: e for j, e in paper.WIND_STEADY_STATE_ERROR_RAD.value.items() if j in mechanism.joints}
    joints = list(expected)
    q = r.q[during][:, mechanism.joint_indices(joints)].mean(axis=0)
    ours = dict(zip(joints, q.tolist()))
    f_W = force_in_world(r, during)
    after = np.abs(r.q[-1]).max()
    signs = np.sign(q) == np.sign(list(expected.values()))
    figures = _run_files(name, "pfl_c", "joint_angles.png", "wrench.png")
    ratio = np.abs(q).mean() / np.abs(list(expected.values())).mean()
    return [
        row(
            name,
            f"PFL-C: steady-state error during the wind ({', '.join(joints)})",
            ", ".join(f"{j} {x:+.4f}" for j, x in zip(joints, q)) + f" rad ({ratio:.2g} x the paper's on average)",
            paper.WIND_STEADY_STATE_ERROR_RAD,
            within(ours, expected, WIND_ERROR_REL_TOL),
            tolerance=f"relative {100 * WIND_ERROR_REL_TOL:g} % per joint (one significant figure given)",
            paper_text=", ".join(f"{j} {x:+.3f}" for j, x in expected.items()) + " rad",
            ours_value=ours,
            paper_value=expected,
            why=WHY_WIND,
            evidence=figures,
            full_duration=True,
        ),
        row(
            name,
            "PFL-C: signs of those errors",
            " ".join("+" if x > 0 else "-" for x in q),
            paper.WIND_STEADY_STATE_ERROR_RAD,
            bool(signs.all()),
            tolerance="each sign equal",
            paper_text=" ".join("+" if x > 0 else "-" for x in expected.values()),
            evidence=figures,
            full_duration=True,
        ),
        row(
            name,
            "PFL-C: F_x, F_y act along -x and -y of the world against the wind",
            f"force in the world ({f_W[0]:+.2f}, {f_W[1]:+.2f}) N",
            paper.WIND_FORCE_DIRECTION,
            bool(f_W[0] < 0 and f_W[1] < 0),
            tolerance="both components negative",
            evidence=figures,
            full_duration=True,
        ),
        row(
            name,
            "PFL-C: stabilizes again after the wind",
            f"max |q| = {after:.1e} rad at {r.t[-1]:.0f} s ({r.t[-1] - end:.0f} s after)",
            paper.WIND_RECOVERY,
            bool(r.completed and after < WIND_RECOVERY_FRACTION * np.abs(q).max()),
            tolerance=f"final max |q| < {WIND_RECOVERY_FRACTION:g} x the error during the wind",
            evidence=figures,
            full_duration=True,
        ),
    ]


def experiment_claims(ctx):
    """Section V (Fig. 10): the experiment's gains without gravity and Coriolis compensation
    bring everything to rest in about 10 s, q3 the slowest."""
    r = ctx.results["pfl_c"]
    joints = ctx.mechanism.joints
    last = r.t >= r.t[-1] - 5.0
    worst = np.abs(r.q[last]).max()
    rt = _response_times(r)
    listing = ", ".join(f"{j} " + ("–" if np.isnan(x) else f"{x:.1f} s") for j, x in zip(joints, rt))
    slowest = None if np.isnan(rt).all() else float(np.nanmax(rt))
    slowest_joint = None if slowest is None else joints[int(np.nanargmax(rt))]
    settled_all = not np.isnan(rt).any()
    figures = _run_files(ctx.name, "pfl_c", "joint_angles.png")
    lo, hi = (EXPERIMENT_RESPONSE_S * (1 + sign * EXPERIMENT_RESPONSE_REL_TOL) for sign in (-1, 1))
    return [
        row(
            ctx.name,
            "PFL-C without compensation, experiment gains: converges (max |q| over the last 5 s)",
            f"{worst:.2e} rad" + _tag(r),
            paper.EXPERIMENT_CONVERGES,
            bool(r.completed and worst < EXPERIMENT_TOL),
            tolerance=f"< {EXPERIMENT_TOL:g} rad",
            evidence=figures,
            full_duration=True,
        ),
        row(
            ctx.name,
            "PFL-C: response time (1 % band) per joint; the slowest about 10 s",
            listing + ("" if slowest is None else f"; slowest {slowest:.1f} s"),
            paper.EXPERIMENT_RESPONSE,
            bool(settled_all and lo <= slowest <= hi),
            tolerance=f"every joint settled, the slowest within {lo:g} to {hi:g} s ('about 10 s': "
            f"relative {100 * EXPERIMENT_RESPONSE_REL_TOL:g} %)",
            paper_text="about 10 s",
            ours_value=slowest,
            paper_value=EXPERIMENT_RESPONSE_S,
            why=WHY_EXPERIMENT,
            evidence=figures,
            full_duration=True,
        ),
        row(
            ctx.name,
            "PFL-C: q3 the slowest joint",
            "order " + _response_order(ctx.mechanism, rt),
            paper.EXPERIMENT_RESPONSE,
            bool(settled_all and slowest_joint == "q3"),
            tolerance="q3's response time the largest",
            paper_text="q3 slowest",
            why=WHY_EXPERIMENT,
            evidence=figures,
            full_duration=True,
        ),
    ]


def mismatch_claims(ctx):
    """Fig. 7: PFL-C stabilizes despite model mismatch (and sensor noise)."""
    r = ctx.results["pfl_c"]
    last = r.t >= r.t[-1] - 5.0
    worst = np.abs(r.q[last]).max()
    return [
        row(
            ctx.name,
            "PFL-C: stabilizes the uncertain plant (max |q| over the last 5 s)",
            f"{worst:.2e} rad" + _tag(r),
            paper.MISMATCH_STABILIZES,
            bool(r.completed and worst < STABILIZED_TOL),
            tolerance=f"< {STABILIZED_TOL:g} rad",
            evidence=_run_files(ctx.name, "pfl_c", "joint_angles.png"),
            full_duration=True,
        )
    ]


def consistency(r) -> np.ndarray:
    """Per state (q then v), the share of time the estimate lies inside its +-2 sigma band: the
    result's own `estimator_consistency` where it has one."""
    if hasattr(r, "estimator_consistency"):
        return np.asarray(r.estimator_consistency(), dtype=float)
    e = r.estimation.x_hat - np.hstack((r.q, r.v))
    k = np.clip(np.searchsorted(r.t, r.estimation.P_t - 1e-9), 0, len(r.t) - 1)
    sigma = np.sqrt(np.maximum(np.diagonal(r.estimation.P, axis1=1, axis2=2), 0.0))
    return np.mean(np.abs(e[k]) <= 2 * sigma, axis=0)


def estimator_claims(ctx):
    """The state estimator of a run with estimated feedback is consistent: each joint angle's
    error inside the filter's own +-2 sigma band most of the time (PFL-C)."""
    r = ctx.results["pfl_c"]
    joints = ctx.mechanism.joints
    inside = consistency(r)[: len(joints)]
    duration = float(r.t[-1] - r.t[0])
    low = [j for j, x in zip(joints, inside) if not x >= CONSISTENCY_MIN]
    mismatch = ctx.name == "uncertain"
    return [
        row(
            ctx.name,
            "PFL-C: the estimate of each joint angle stays inside its ±2σ band",
            ", ".join(f"{j} {100 * x:.0f} %" for j, x in zip(joints, inside))
            + (
                "; outside: "
                + ", ".join(f"{j} about {(1 - x) * duration:.1f} s" for j, x in zip(joints, inside) if j in low)
                if low
                else ""
            ),
            paper.ESTIMATOR_CONSISTENT,
            bool(not low),
            tolerance=f">= {100 * CONSISTENCY_MIN:g} % of the time per joint (95 % for a consistent filter)",
            paper_text="consistent (no numbers)",
            ours_value=dict(zip(joints, inside.tolist())),
            why=WHY_ESTIMATOR_MISMATCH if mismatch else "",
            evidence=_run_files(ctx.name, "pfl_c", "estimation_error.png", "summary.json"),
        )
    ]


def tracking_claims(ctx):
    """Fig. 5 shows tracking without numbers: report the tracking error."""
    claims = []
    n = len(ctx.mechanism.joints)
    for mode, r in ctx.results.items():
        settled = r.t >= r.t[-1] / 3
        rms = np.sqrt(np.mean((r.q[settled] - r.x_ref[settled, :n]) ** 2, axis=0))
        claims.append(
            row(
                ctx.name,
                f"{mode.upper().replace('_', '-')}: tracks the sinusoidal reference (RMS error after the first third)",
                ", ".join(f"{j} {x:.2g} rad" for j, x in zip(ctx.mechanism.joints, rms)) + _tag(r),
                paper.TRACKING,
                None,
                checked="the RMS error of each joint from the reference after the first third of the run; the "
                "paper's Fig. 5 shows the tracking without numbers",
                evidence=_run_files(ctx.name, mode, "joint_angles.png"),
            )
        )
    return claims


def margin_claims(ctx):
    """Linearized stability as load mass and platform inertia of the simulated plant are scaled
    (the controller keeps the nominal model): from `ctx.margins`."""
    sweeps, largest = ctx.margins
    factors = MARGIN_FACTORS

    def fmt(p):
        if largest[p, "pfl_c"] == factors[-1]:
            return "stable over the whole sweep"
        return f"stable up to x{largest[p, 'pfl_c']}"

    return [
        row(
            ctx.name,
            f"PFL-C under {p.replace('_', ' ')} mismatch x{factors[0]:g} to x{factors[-1]:g} (linearized; margins.png)",
            f"{fmt(p)}; max Re from {sweeps[p, 'pfl_c'].min():.3f} to {sweeps[p, 'pfl_c'].max():.3f} 1/s",
            paper.MISMATCH_ROBUST,
            None,
            checked="the largest factor with every pole of the linearized loop in the left half plane; the "
            "paper simulates only Table I's mismatch (see uncertain)",
            evidence=["margins.png"],
        )
        for p in ("load_mass", "platform_inertia")
    ]


def _response_order(mechanism, rt) -> str:
    settled = [(x, j) for j, x in zip(mechanism.joints, rt) if x is not None and not np.isnan(x)]
    return " < ".join(j for _, j in sorted(settled)) if settled else "none settled"


def thruster_claims(ctx):
    """Beyond the paper: the PFL-C run on the platform's thrusters (docs/thrusters.md), beside
    the same scenario on the ideal actuation where `reproduce` ran it."""
    r = ctx.results["pfl_c"]
    summary = r.summary()
    last = r.t >= r.t[-1] - 5.0
    worst = np.abs(r.q[last]).max()
    rt = [np.nan if x is None else x for x in summary["response_time_s"]]
    figures = _run_files(ctx.name, "pfl_c", "joint_angles.png", "wrench.png", "thrusts.png", "summary.json")
    return [
        row(
            ctx.name,
            "PFL-C on the thrusters: max |q| over the last 5 s",
            f"{worst:.2e} rad" + _tag(r),
            paper.THRUSTERS_NOT_IN_PAPER,
            None,
            checked="the largest joint angle over the last 5 s",
            evidence=figures,
            full_duration=True,
        ),
        row(
            ctx.name,
            "PFL-C on the thrusters: response time (1 % band) per joint, fastest first",
            ", ".join(f"{j} " + ("–" if np.isnan(x) else f"{x:.1f} s") for j, x in zip(ctx.mechanism.joints, rt))
            + f"; order {_response_order(ctx.mechanism, rt)}",
            paper.EXPERIMENT_RESPONSE if not ctx.scenario.controller.compensation else paper.THRUSTERS_NOT_IN_PAPER,
            None,
            checked="each joint's response time and their order (the paper's experiment, section V, says "
            "about 10 s with q3 slowest, in words)",
            evidence=figures,
            full_duration=True,
        ),
        row(
            ctx.name,
            "Thrusters: peak thrust, share of samples at the thrust limit, |u - u_realized| max",
            "peak " + ", ".join(f"{x:.1f}" for x in summary["thrust_peak_N"]) + " N; "
            f"at the limit {100 * summary['saturation_fraction']:.1f} % of samples; "
            "|u - u_realized| max " + ", ".join(f"{x:.3g}" for x in summary["allocation_error_max"]),
            paper.THRUSTERS_NOT_IN_PAPER,
            None,
            checked="thrust, saturation and allocation error of the run",
            evidence=figures,
        ),
        row(
            ctx.name,
            "Thrusters: electrical energy and mean power over the run (momentum theory)",
            f"{summary['energy_J']:.0f} J, {summary['mean_power_W']:.1f} W"
            if summary["energy_J"] is not None
            else "not available",
            paper.THRUSTERS_NOT_IN_PAPER,
            None,
            checked="electrical energy by momentum theory (docs/thrusters.md)",
            evidence=figures,
        ),
    ]


def lag_sweep_claims(ctx):
    """How much motor lag PFL-C tolerates (linearized, thrusters at q = 0): `ctx.lag_sweeps`."""
    rows = []
    for gains, (taus, max_real, largest) in ctx.lag_sweeps.items():
        rows.append(
            row(
                ctx.name,
                f"PFL-C with {gains} gains on the thrusters: stable up to a motor time constant of "
                "(linearized; motor_lag.png)",
                (
                    "every time constant tried"
                    if largest == taus[-1]
                    else ("none tried" if largest is None else f"{largest:g} s")
                )
                + f" (max Re {max_real.min():.3g} to {max_real.max():.3g} 1/s over {taus[0]:g} to {taus[-1]:g} s)",
                paper.THRUSTERS_NOT_IN_PAPER,
                None,
                checked="the largest motor time constant with every pole of the linearized loop in the left half plane",
                evidence=["motor_lag.png"],
            )
        )
    return rows


CLAIMS = {
    "poles": pole_claims,
    "convergence": convergence_claims,
    "response_time": response_time_claims,
    "margins": margin_claims,
    "tracking": tracking_claims,
    "wind": wind_claims,
    "mismatch": mismatch_claims,
    "estimator": estimator_claims,
    "experiment": experiment_claims,
    "thrusters": thruster_claims,
    "lag_sweep": lag_sweep_claims,
}

# Which claims each of the paper's scenarios checks, in the order `reproduce` runs them.
CLAIMS_BY_SCENARIO = {
    "planar_2dof": ("poles", "convergence"),
    "case_a": ("poles", "convergence", "response_time", "margins"),
    "case_b": ("poles", "convergence"),
    "non_equilibrium": ("convergence",),
    "tracking": ("tracking",),
    "wind_heavy_load": ("wind",),
    "case_a_estimated": ("convergence", "estimator"),
    "uncertain": ("mismatch", "estimator"),
    "experiment_known_load": ("experiment",),
    "experiment_unknown_load": ("experiment",),
}
PAPER_SCENARIOS = tuple(CLAIMS_BY_SCENARIO)
# Beyond the paper: the same controllers on the platform's real actuators (PFL-C only).
THRUSTER_CLAIMS_BY_SCENARIO = {
    "case_a_thrusters": ("thrusters", "lag_sweep"),
    "experiment_known_load_thrusters": ("thrusters",),
    "experiment_unknown_load_thrusters": ("thrusters",),
}
THRUSTER_SCENARIOS = tuple(THRUSTER_CLAIMS_BY_SCENARIO)
LAG_SWEEP_TIME_CONSTANTS = np.concatenate(([0.0], np.geomspace(0.005, 2.0, 14)))  # [s]
# The scenarios whose PFL-C runs make Table II's rows.
TABLE_II_SCENARIOS = tuple(paper.TABLE_II)
