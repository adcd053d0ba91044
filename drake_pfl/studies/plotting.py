"""Figures in the style of the paper (matplotlib, written whole).

Figures are `matplotlib.figure.Figure` objects drawn inside a style context: importing this
module selects no backend and changes no global setting. Each plot function saves its figure (PNG
and PDF, `_save`) and returns it laid out: its layout engine is removed once the PNG is laid out
(drake_pfl/io.py, `lay_out`), so a caller who resizes it sets `fig.set_layout_engine("constrained")`
again first.
"""

import functools

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from drake_pfl.io import save_figure

# One style for every figure.
STYLE = {
    "figure.dpi": 100,
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "lines.linewidth": 1.4,
    "axes.prop_cycle": matplotlib.cycler(color=["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]),
}


def _styled(plot):
    """Draws and saves `plot`'s figure in STYLE, leaving matplotlib's global settings alone."""

    @functools.wraps(plot)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return plot(*args, **kwargs)

    return wrapper


def _subplots(*args, figsize, **kwargs):
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(*args, **kwargs)


def _tex(joint: str, *, rate: bool = False) -> str:
    """A joint's name as math: q4 -> $q_{4}$ ($\\dot q_{4}$ for its rate)."""
    head, digits = joint.rstrip("0123456789"), joint[len(joint.rstrip("0123456789")) :]
    symbol = f"\\dot {head}" if rate else head
    return f"${symbol}_{{{digits}}}$" if digits else f"${symbol}$"


def _save(fig, path):
    """PNG at `path` and the same figure as PDF beside it."""
    from pathlib import Path

    path = Path(path)
    save_figure(fig, path)  # laid out once, for both files
    if path.suffix == ".png":
        save_figure(fig, path.with_suffix(".pdf"))
    return fig


# The smallest span a y axis is drawn with, so that numerical noise (1e-19 rad, 1e-6 N m) is
# drawn flat instead of filling the panel.
MIN_SPAN = {"rad": 1e-3, "rad/s": 1e-3, "N": 1e-2, "N m": 1e-2}
# The wrench panels' zoom starts here, after the initial transient of the wrench [s].
WRENCH_ZOOM_FROM_S = 0.5
# Every time-series figure has this width [in], so that figures shown side by side line up.
FIGURE_WIDTH = 9.0
ESTIMATION_RMS_WINDOW_S = 0.1  # the moving RMS of the rate errors [s]

CONTROLLER_LABELS = {"pfl_s": "PFL-S (standard)", "pfl_c": "PFL-C (with coupling)"}
CONTROLLER_COLORS = {"pfl_s": "tab:blue", "pfl_c": "tab:orange"}
WRENCH_LABELS = {"fx": r"$F_x$", "fy": r"$F_y$", "tz": r"$\tau_z$"}


def ensure_min_span(ax, span: float) -> None:
    """Widens the y axis of `ax` about its middle to at least `span` (never narrows it)."""
    lo, hi = ax.get_ylim()
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo >= span:
        return
    mid = 0.5 * (lo + hi)
    ax.set_ylim(mid - span / 2, mid + span / 2)


def _finite_limits(ax, *series):
    """y limits of `ax` over the finite values of `series` (with 5 % margins), if any."""
    values = np.concatenate([np.ravel(np.asarray(x, dtype=float)) for x in series]) if series else np.array([])
    values = values[np.isfinite(values)]
    if values.size:
        lo, hi = values.min(), values.max()
        pad = 0.05 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad) if hi > lo else ax.set_ylim(lo - 1, hi + 1)


@_styled
def plot_joint_angles(result, path, *, title=None):
    """Joint angles over time, actuated joints above, passive joints below (Fig. 4a, c)."""
    mech = result.scenario.mechanism
    ny = mech.num_outputs
    fig, axes = _subplots(2, 1, sharex=True, figsize=(FIGURE_WIDTH, 5))
    groups = ((axes[0], range(ny), "actuated"), (axes[1], range(ny, len(mech.joints)), "passive"))
    for ax, joints, kind in groups:
        for i in joints:
            (line,) = ax.plot(result.t, result.q[:, i], label=_tex(mech.joints[i]))
            ax.plot(result.t, result.x_ref[:, i], "--", color=line.get_color(), lw=0.8)
        ax.set_ylabel(f"{kind} joint angle [rad]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", ncol=3)
        ensure_min_span(ax, MIN_SPAN["rad"])
    axes[1].set_xlabel("time [s]  (dashed: reference)")
    axes[0].set_title(title or _title(result))
    _shade_wind(result, axes)
    return _save(fig, path)


@_styled
def plot_wrench(result, path, *, title=None):
    """Commanded wrench over time: forces above, torque below (Fig. 4b, d); the whole run on the
    left, from WRENCH_ZOOM_FROM_S on the right (the initial transient of the wrench would flatten
    the rest)."""
    components = result.scenario.mechanism.wrench_components
    forces = [i for i, c in enumerate(components) if c != "tz"]
    torques = [i for i, c in enumerate(components) if c == "tz"]
    rows = [(forces, "force", "N")] + ([(torques, "torque", "N m")] if torques else [])
    zoomed = result.t >= WRENCH_ZOOM_FROM_S
    columns = 2 if zoomed.sum() > 1 else 1
    fig, axes = _subplots(
        len(rows), columns, sharex="col", squeeze=False, figsize=(FIGURE_WIDTH, 2.4 * len(rows) + 0.6)
    )
    for r, (indices, kind, unit) in enumerate(rows):
        for col in range(columns):
            ax = axes[r, col]
            window = zoomed if col == 1 else slice(None)
            for i in indices:
                ax.plot(result.t[window], result.u[window, i], label=WRENCH_LABELS[components[i]])
            if col == 1:
                _finite_limits(ax, result.u[window][:, indices])
            ensure_min_span(ax, MIN_SPAN[unit])
            ax.grid(True, alpha=0.3)
            ax.set_ylabel(f"commanded {kind} [{unit}]")
        axes[r, 0].legend(loc="upper right")
    for col in range(columns):
        axes[-1, col].set_xlabel("time [s]")
    axes[0, 0].set_title(title or _title(result), loc="left")
    if columns == 2:
        axes[0, 1].set_title(f"from t = {WRENCH_ZOOM_FROM_S:g} s", fontsize="small")
    _shade_wind(result, axes.ravel())
    return _save(fig, path)


@_styled
def plot_thrusts(result, path, *, title=None):
    """A thruster run (actuation: thrusters): each thruster's thrust (solid, after the motor lag
    and the limits) and its command (dotted, the same colour) between the limits (grey dashed);
    below, the wrench the thrusts make (u_realized, solid) against the commanded one (dotted),
    forces and torque apart."""
    rec = result.thrusters
    if rec is None:
        raise ValueError("plot_thrusts: the run has no thrusters (actuation: thrusters)")
    components = result.scenario.mechanism.wrench_components
    forces = [i for i, c in enumerate(components) if c != "tz"]
    torques = [i for i, c in enumerate(components) if c == "tz"]
    rows = [(forces, "force", "N")] + ([(torques, "torque", "N m")] if torques else [])
    fig, axes = _subplots(
        1 + len(rows), 1, sharex=True, squeeze=False, figsize=(FIGURE_WIDTH, 2.4 * (1 + len(rows)) + 0.6)
    )
    axes = axes[:, 0]
    ax = axes[0]
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for i in range(rec.config.count):
        color = colors[i % len(colors)]
        ax.plot(result.t, rec.thrust[:, i], color=color, label=f"thruster {i + 1}")
        ax.plot(result.t, rec.thrust_command[:, i], color=color, linestyle=":", linewidth=1.0)
    for limit in (rec.config.min_thrust, rec.config.max_thrust):
        ax.axhline(limit, color="0.5", linestyle="--", linewidth=0.8)
    ensure_min_span(ax, MIN_SPAN["N"])
    ax.set_ylabel("thrust [N]")
    ax.legend(loc="upper right", ncol=min(rec.config.count, 4), title="solid: thrust, dotted: command")
    for ax, (indices, kind, unit) in zip(axes[1:], rows):
        for i in indices:
            color = colors[i % len(colors)]
            label = WRENCH_LABELS[components[i]]
            ax.plot(result.t, rec.u_realized[:, i], color=color, label=f"{label} realized")
            ax.plot(result.t, result.u[:, i], color=color, linestyle=":", linewidth=1.0, label=f"{label} commanded")
        realized, commanded = rec.u_realized[:, indices], result.u[:, indices]
        reach = np.nanmax(np.abs(realized)) if np.isfinite(realized).any() else 0.0
        beyond = np.nanmax(np.abs(commanded)) if np.isfinite(commanded).any() else 0.0
        if beyond > 3.0 * reach > 0.0:  # the thrusters' reach, with the command beyond the axes
            _finite_limits(ax, realized)
            ax.text(
                0.01,
                0.04,
                f"commanded beyond the axes (to {beyond:.4g} {unit}: wrench.png)",
                transform=ax.transAxes,
                fontsize="small",
            )
        else:
            _finite_limits(ax, realized, commanded)
        ensure_min_span(ax, MIN_SPAN[unit])
        ax.set_ylabel(f"{kind} [{unit}]")
        ax.legend(loc="upper right", ncol=2)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title or _title(result), loc="left")
    _shade_wind(result, axes)
    return _save(fig, path)


def moving_rms(t, x, window):
    """The RMS of each column of `x` over the trailing `window` seconds, at the samples `t`."""
    x = np.asarray(x, dtype=float)
    t = np.asarray(t, dtype=float)
    c = np.concatenate((np.zeros((1, x.shape[1])), np.cumsum(np.nan_to_num(x) ** 2, axis=0)))
    start = np.searchsorted(t, t - window)
    count = np.maximum(np.arange(1, len(t) + 1) - start, 1)[:, None]
    return np.sqrt((c[1:] - c[start]) / count)


@_styled
def plot_estimation_error(result, path, *, title=None):
    """Estimation error x̂ - x per joint with the filter's 2 sigma (from its covariance, every
    10 ms): the angle errors above (dotted: ±2σ); below, for the rates, whose error is white
    noise that would fill the panel, its moving RMS over ESTIMATION_RMS_WINDOW_S (dotted: 2σ)."""
    mech = result.scenario.mechanism
    n = len(mech.joints)
    e = result.estimation_error()
    sigma = np.sqrt(np.maximum(np.diagonal(result.estimation.P, axis1=1, axis2=2), 0.0))
    fig, (ax_q, ax_v) = _subplots(2, 1, sharex=True, figsize=(FIGURE_WIDTH, 5))
    for i in range(n):
        (line,) = ax_q.plot(result.t, e[:, i], lw=0.8, label=_tex(mech.joints[i]))
        for sign in (1, -1):
            ax_q.plot(result.estimation.P_t, sign * 2 * sigma[:, i], ":", color=line.get_color(), lw=0.8)
    rms = moving_rms(result.t, e[:, n:], ESTIMATION_RMS_WINDOW_S)
    for i in range(n):
        (line,) = ax_v.plot(result.t, rms[:, i], lw=0.8, label=_tex(mech.joints[i], rate=True))
        ax_v.plot(result.estimation.P_t, 2 * sigma[:, n + i], ":", color=line.get_color(), lw=0.8)
    ax_q.set_ylabel("angle error [rad]")
    ax_v.set_ylabel(f"rate error, RMS over {ESTIMATION_RMS_WINDOW_S:g} s [rad/s]")
    finite = np.isfinite(e[:, :n])
    spread = np.sqrt(np.mean(e[:, :n][finite] ** 2)) if finite.any() else 1.0
    ax_q.set_ylim(-8 * spread, 8 * spread)
    settled = min(1.0, result.t[-1] / 2)  # past the filter's initial transient [s]
    band = 2 * sigma[result.estimation.P_t >= settled, n:]
    top = np.nanmax(np.concatenate((rms[result.t >= settled].ravel(), band.ravel(), [0.0])))
    ax_v.set_ylim(0.0, 1.5 * top if np.isfinite(top) and top > 0 else 1.0)
    for ax, unit in ((ax_q, "rad"), (ax_v, "rad/s")):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", ncol=5, fontsize="small")
        ensure_min_span(ax, MIN_SPAN[unit])
    ax_v.set_xlabel("time [s]  (dotted: 2σ of the filter)")
    ax_q.set_title(title or f"{_title(result)}: estimation error")
    return _save(fig, path)


@_styled
def plot_comparison(results, path, *, title=None):
    """Each joint under both controllers (Fig. 3a), with the reference (dashed, black):
    `results` maps mode -> result."""
    first = next(iter(results.values()))
    joints = first.scenario.mechanism.joints
    fig, axes = _subplots(len(joints), 1, sharex=True, squeeze=False, figsize=(FIGURE_WIDTH, 1.6 * len(joints) + 1))
    axes = axes[:, 0]
    for i, ax in enumerate(axes):
        for mode, result in results.items():
            ax.plot(result.t, result.q[:, i], color=CONTROLLER_COLORS[mode], label=CONTROLLER_LABELS[mode])
        ax.plot(first.t, first.x_ref[:, i], "--", color="k", lw=0.8, label="reference")
        ax.set_ylabel(f"{_tex(joints[i])} [rad]")
        ax.grid(True, alpha=0.3)
        ensure_min_span(ax, MIN_SPAN["rad"])
    axes[0].legend(loc="upper right", ncol=3)
    axes[0].set_title(title or f"{_name(first)}: PFL-S vs PFL-C")
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


@_styled
def plot_poles(linearizations, path, *, title="Closed-loop poles"):
    """Continuous-time poles of each controller (Fig. 3b): the whole spectrum and a zoom
    on the imaginary axis."""
    fig, (ax_all, ax_zoom) = _subplots(1, 2, figsize=(FIGURE_WIDTH, 4))
    for lin in linearizations:
        for ax in (ax_all, ax_zoom):
            ax.plot(
                lin.poles.real,
                lin.poles.imag,
                "x",
                ms=8,
                mew=2,
                color=CONTROLLER_COLORS[lin.controller],
                label=CONTROLLER_LABELS[lin.controller],
            )
    by_mode = {lin.controller: lin for lin in linearizations}
    if {"pfl_s", "pfl_c"} <= set(by_mode):
        # The shift the coupling makes (green arrows): each PFL-S pole on the imaginary
        # axis to the nearest PFL-C pole.
        targets = by_mode["pfl_c"].poles
        for z in by_mode["pfl_s"].poles[np.abs(by_mode["pfl_s"].poles.real) < 1e-6]:
            w = targets[np.argmin(np.abs(targets - z))]
            ax_zoom.annotate(
                "",
                xy=(w.real, w.imag),
                xytext=(z.real, z.imag),
                arrowprops=dict(arrowstyle="->", color="tab:green", lw=1.5),
            )
    slow = np.concatenate([lin.poles[np.abs(lin.poles) < 10] for lin in linearizations])
    if slow.size:
        span = max(1.0, np.abs(slow.real).max(), np.abs(slow.imag).max()) * 1.2
        ax_zoom.set_xlim(-span, 0.25 * span)
        ax_zoom.set_ylim(-span, span)
    for ax in (ax_all, ax_zoom):
        ax.axvline(0.0, color="k", lw=0.8)
        ax.axhline(0.0, color="k", lw=0.5, alpha=0.5)
        ax.set_xlabel(r"Re(s) [1/s]")
        ax.set_ylabel(r"Im(s) [rad/s]")
        ax.grid(True, alpha=0.3)
    ax_all.set_title(title)
    ax_zoom.set_title("near the imaginary axis")
    ax_zoom.legend(loc="lower left")
    return _save(fig, path)


def _shade_wind(result, axes):
    """The wind windows in orange, as in the paper's Fig. 6."""
    for window in result.scenario.wind.windows:
        for ax in axes:
            ax.axvspan(window.start, min(window.end, result.t[-1]), color="tab:orange", alpha=0.15, lw=0)


def _name(result) -> str:
    """The run's name: its `name` if it has one (reproduce gives its runs the scenario's name and
    controller), else the scenario's model."""
    return getattr(result, "name", None) or result.scenario.model


def run_title(scenario_name: str, mode: str) -> str:
    """A run's name for its figures: the scenario's name and the controller."""
    return f"{scenario_name}, {CONTROLLER_LABELS[mode]}"


def _title(result):
    return result.name or run_title(result.scenario.model, result.scenario.controller.mode)


@_styled
def plot_eigenvalues(linearizations, path, *, title="Eigenvalues of the sampled loop"):
    """The eigenvalues z of each controller's sampled closed loop (at its controller rate): on
    the unit circle, and, to resolve those within 1 % of it (the slow poles, z = exp(s T)), |z|
    against arg z with the unit circle at |z| = 1."""
    fig, (ax_all, ax_zoom) = _subplots(1, 2, figsize=(FIGURE_WIDTH, 4))
    theta = np.linspace(0, 2 * np.pi, 721)
    for lin in linearizations:
        z = lin.eigenvalues
        style = dict(ms=7, mew=1.5, color=CONTROLLER_COLORS[lin.controller])
        ax_all.plot(z.real, z.imag, "x", **style)
        near = np.abs(z) > 0.99
        ax_zoom.plot(
            np.abs(z[near]),
            np.angle(z[near]),
            "x",
            **style,
            label=f"{CONTROLLER_LABELS[lin.controller]}, max |z| = {np.abs(z).max():.6f}",
        )
    ax_all.plot(np.cos(theta), np.sin(theta), color="k", lw=0.8)
    ax_all.set_aspect("equal")
    ax_all.set_xlim(-1.1, 1.1)
    ax_all.set_ylim(-1.1, 1.1)
    ax_all.set_xlabel("Re(z)")
    ax_all.set_ylabel("Im(z)")
    ax_zoom.axvline(1.0, color="k", lw=0.8)
    z = np.concatenate([lin.eigenvalues for lin in linearizations])
    mags = np.abs(z)[np.abs(z) > 0.99]
    span = max(1.0 - mags.min(), 1e-5) * 1.3 if mags.size else 0.01
    ax_zoom.set_xlim(1.0 - span, 1.0 + 0.3 * span)
    ensure_min_span(ax_zoom, 1e-3)
    ax_zoom.set_xlabel("|z|  (unit circle: |z| = 1)")
    ax_zoom.set_ylabel("arg z [rad]")
    for ax in (ax_all, ax_zoom):
        ax.grid(True, alpha=0.3)
    rate = ", ".join(sorted({f"{1 / lin.period:g} Hz" for lin in linearizations}))
    fig.suptitle(f"{title} ({rate})", fontsize="medium")  # a long scenario name fits across both panels
    ax_all.set_title("the unit disc", fontsize="medium")
    ax_zoom.set_title("within 1 % of the unit circle", fontsize="medium")
    fig.legend(*ax_zoom.get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize="small")
    return _save(fig, path)


@_styled
def plot_stability_margins(factors, sweeps, path, *, title="Stability under model mismatch (linearized)"):
    """Max Re of the closed-loop poles against the simulated plant's parameter scale;
    `sweeps` maps (parameter, mode) -> max Re per factor."""
    parameters = sorted({p for p, _ in sweeps})
    fig, axes = _subplots(1, len(parameters), figsize=(5 * len(parameters), 3.8), sharey=True)
    for ax, parameter in zip(np.atleast_1d(axes), parameters):
        for (p, mode), max_real in sweeps.items():
            if p == parameter:
                ax.semilogx(factors, max_real, "o-", color=CONTROLLER_COLORS[mode], label=CONTROLLER_LABELS[mode])
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(f"simulated {parameter.replace('_', ' ')} / nominal")
        ax.set_ylabel("max Re(s) [1/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower left")
    np.atleast_1d(axes)[0].set_title(title)
    return _save(fig, path)


@_styled
def plot_campaign_histograms(rows, path):
    """Histograms of a campaign's figures, successes and failures stacked."""
    keys = [
        ("final_abs_q", "max |q| over the last second [rad]"),
        ("max_abs_u", "max |u| [N or N m]"),
        ("response_time_q4_s", "response time q4 [s]"),
        ("response_time_q5_s", "response time q5 [s]"),
    ]
    fig, axes = _subplots(1, len(keys), figsize=(4 * len(keys), 3.2))
    drawn = []
    for ax, (key, label) in zip(axes, keys):
        groups = [[r[key] for r in rows if r[key] is not None and r["success"] == ok] for ok in (True, False)]
        if any(groups):
            ax.hist(groups, bins=15, stacked=True, color=["tab:green", "tab:red"], label=["success", "failure"])
            drawn.append(ax)
        else:  # e.g. every run failed before this figure existed
            ax.text(0.5, 0.5, "no values", transform=ax.transAxes, ha="center", va="center", color="0.4")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.3)
    if drawn:
        drawn[0].legend(loc="upper right")
    n, ok = len(rows), sum(r["success"] for r in rows)
    axes[0].set_title(f"{ok} of {n} runs succeeded")
    return _save(fig, path)


@_styled
def plot_motor_lag_sweep(sweeps, path, *, title="PFL-C on the thrusters: stability against motor lag (linearized)"):
    """Max Re of the closed-loop poles against the motor time constant; `sweeps` maps a gain set's
    name -> (time constants, max Re, largest stable)."""
    fig, ax = _subplots(1, 1, figsize=(6.5, 3.8))
    for gains, (taus, max_real, largest) in sweeps.items():
        taus = np.asarray(taus, dtype=float)
        shown = taus > 0
        # The grid's last stable point, not the crossing itself (which lies before the next point).
        label = f"{gains} gains" + ("" if largest is None else f" (stable at each tried up to {largest:.3g} s)")
        ax.semilogx(taus[shown], max_real[shown], "o-", label=label)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("motor time constant [s]")
    ax.set_ylabel("max Re(s) [1/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(title)
    return _save(fig, path)
