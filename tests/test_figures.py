"""Every figure function writes a non-empty PNG and PDF with the expected axis labels, the
scenario's name in its title, a minimum axis span (numerical noise drawn flat), the reference
where there is one and a zoomed wrench panel; the report lists every scenario with its verdict;
the trajectory reference."""

import numpy as np
import pytest

from drake_pfl.scenario import Scenario, load_scenario
from drake_pfl.studies.analysis import linearize
from drake_pfl.studies.plotting import (
    MIN_SPAN,
    WRENCH_ZOOM_FROM_S,
    plot_comparison,
    plot_eigenvalues,
    plot_estimation_error,
    plot_joint_angles,
    plot_poles,
    plot_thrusts,
    plot_wrench,
)
from drake_pfl.studies.reproduce.report import report_html
from drake_pfl.studies.simulate import simulate


@pytest.fixture(scope="module")
def short_runs():
    runs = {}
    for mode in ("pfl_s", "pfl_c"):
        s = Scenario(feedback="observed")
        s.initial_state.q = [0.1, 0.2, 0.4, -0.1, -0.2]
        s.controller.mode = mode
        runs[mode] = simulate(scenario=s, t_final=1.0)
        runs[mode].name = f"my_scenario, {mode}"
    return runs


@pytest.fixture(scope="module")
def resting_run():
    """At the equilibrium on the true state: q stays 0 up to numerical noise (< 1e-12 rad)."""
    s = Scenario()
    s.initial_state.q = [0.0] * 5
    return simulate(scenario=s, t_final=1.0)


def span(ax):
    lo, hi = ax.get_ylim()
    return hi - lo


def labels(fig):
    return [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]


def written(path):
    assert path.stat().st_size > 5_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pdf = path.with_suffix(".pdf")
    assert pdf.read_bytes()[:5] == b"%PDF-"
    return True


def test_joint_angles_figure(short_runs, tmp_path):
    fig = plot_joint_angles(short_runs["pfl_c"], tmp_path / "q.png")
    assert written(tmp_path / "q.png")
    assert labels(fig) == [
        ("", "actuated joint angle [rad]"),
        ("time [s]  (dashed: reference)", "passive joint angle [rad]"),
    ]
    assert fig.axes[0].get_title() == "my_scenario, pfl_c"  # the run's name, not the model's


def test_wrench_figure_has_a_zoom_after_the_initial_spike(short_runs, tmp_path):
    fig = plot_wrench(short_runs["pfl_c"], tmp_path / "u.png", title="case_b, PFL-C")
    assert written(tmp_path / "u.png")
    force, torque = ("", "commanded force [N]"), ("time [s]", "commanded torque [N m]")
    assert labels(fig) == [force, force, torque, torque]
    assert fig.axes[0].get_title(loc="left") == "case_b, PFL-C"
    zoom = fig.axes[1]
    assert zoom.get_xlim()[0] >= WRENCH_ZOOM_FROM_S - 0.05
    r = short_runs["pfl_c"]
    later = r.u[r.t >= WRENCH_ZOOM_FROM_S, :2]
    # the zoom is scaled to what follows the spike, not to the spike
    assert span(zoom) < 1.2 * np.ptp(later) + MIN_SPAN["N"] and span(fig.axes[0]) > 2 * span(zoom)


def test_flat_signals_are_drawn_flat(resting_run, tmp_path):
    assert np.abs(resting_run.q).max() < 1e-9  # numerical noise only
    fig = plot_joint_angles(resting_run, tmp_path / "q.png")
    assert all(span(ax) >= MIN_SPAN["rad"] for ax in fig.axes)
    fig = plot_wrench(resting_run, tmp_path / "u.png")
    assert all(span(ax) >= MIN_SPAN["N"] * (1 - 1e-9) for ax in fig.axes)


def test_comparison_figure_draws_the_reference(short_runs, tmp_path):
    fig = plot_comparison(short_runs, tmp_path / "c.png", title="tracking: PFL-S vs PFL-C")
    assert written(tmp_path / "c.png")
    assert [y for _, y in labels(fig)] == [f"$q_{{{i}}}$ [rad]" for i in range(1, 6)]
    assert labels(fig)[-1][0] == "time [s]"
    assert fig.axes[0].get_title() == "tracking: PFL-S vs PFL-C"
    for ax in fig.axes:
        (ref,) = [line for line in ax.get_lines() if line.get_label() == "reference"]
        assert ref.get_linestyle() == "--"
        assert span(ax) >= MIN_SPAN["rad"]


def test_estimation_error_figure(short_runs, tmp_path):
    fig = plot_estimation_error(short_runs["pfl_c"], tmp_path / "e.png")
    assert written(tmp_path / "e.png")
    assert [y for _, y in labels(fig)] == ["angle error [rad]", "rate error, RMS over 0.1 s [rad/s]"]
    legend = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    assert legend == [f"$\\dot q_{{{i}}}$" for i in range(1, 6)]  # rates, not q1-q5
    assert fig.axes[1].get_ylim()[0] == 0.0  # an RMS: lines, not a solid block of noise


def test_thrusts_figure_shows_the_thrusters_reach_and_says_where_the_command_goes(short_runs, tmp_path):
    run = simulate(scenario=load_scenario("case_a_thrusters"), t_final=0.3)
    fig = plot_thrusts(run, tmp_path / "f.png")
    assert written(tmp_path / "f.png")
    assert [y for _, y in labels(fig)] == ["thrust [N]", "force [N]", "torque [N m]"]
    rec = run.thrusters
    thrust_lines = [line for line in fig.axes[0].get_lines() if line.get_linestyle() == "-"]
    assert len(thrust_lines) == rec.config.count
    # The simulation gains command far beyond the thrusters' reach: the force axis is scaled to
    # what they make, and the figure says where the command goes.
    force_ax = fig.axes[1]
    lo, hi = force_ax.get_ylim()
    assert np.abs(run.u[:, :2]).max() > 3 * max(abs(lo), abs(hi))
    assert max(abs(lo), abs(hi)) >= np.abs(rec.u_realized[:, :2]).max()
    assert any("commanded beyond the axes" in t.get_text() for t in force_ax.texts)
    with pytest.raises(ValueError, match="no thrusters"):
        plot_thrusts(short_runs["pfl_c"], tmp_path / "g.png")


def test_moving_rms_of_a_constant_and_of_a_sine():
    from drake_pfl.studies.plotting import moving_rms

    t = np.linspace(0, 10, 10001)
    x = np.column_stack((np.full_like(t, 3.0), np.sin(2 * np.pi * 10 * t)))
    rms = moving_rms(t, x, 0.1)  # one period of the sine: RMS 1/sqrt(2)
    np.testing.assert_allclose(rms[t > 0.2, 0], 3.0, rtol=1e-12)
    np.testing.assert_allclose(rms[t > 0.2, 1], 1 / np.sqrt(2), rtol=0.02)


def test_poles_figure(tmp_path):
    lins = [
        linearize(Scenario(model="planar_double_pendulum", controller=dataclass_mode(m))) for m in ("pfl_s", "pfl_c")
    ]
    fig = plot_poles(lins, tmp_path / "p.png")
    assert written(tmp_path / "p.png")
    assert labels(fig) == [("Re(s) [1/s]", "Im(s) [rad/s]")] * 2


def test_eigenvalues_figure_on_the_unit_circle(tmp_path):
    lins = [
        linearize(Scenario(model="planar_double_pendulum", controller=dataclass_mode(m))) for m in ("pfl_s", "pfl_c")
    ]
    fig = plot_eigenvalues(lins, tmp_path / "z.png", title="planar_2dof: eigenvalues")
    assert written(tmp_path / "z.png")
    whole, zoom = fig.axes
    assert fig.get_suptitle() == "planar_2dof: eigenvalues (1000 Hz)"
    circle = max(whole.get_lines(), key=lambda line: len(line.get_xdata()))
    np.testing.assert_allclose(np.hypot(circle.get_xdata(), circle.get_ydata()), 1.0, atol=1e-12)
    # the zoom resolves PFL-C's slowest eigenvalue inside the circle (|z| = exp(max Re s T) < 1)
    z_max = np.abs(lins[1].eigenvalues).max()
    assert np.exp(lins[1].poles.real.max() * lins[1].period) == pytest.approx(z_max, abs=1e-6)
    lo, hi = zoom.get_xlim()
    assert lo < z_max < 1.0 < hi and (1.0 - lo) < 0.05


def test_a_long_eigenvalue_title_overlaps_no_other_text_and_stays_on_the_figure(tmp_path):
    """The title with the longest shipped scenario name (as reproduce writes it) runs into
    neither panel's title, and every title lies within the saved figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    lins = [
        linearize(Scenario(model="planar_double_pendulum", controller=dataclass_mode(m))) for m in ("pfl_s", "pfl_c")
    ]
    title = "crane_closed_loop_shaped_pfl_c_thrusters: eigenvalues of the sampled loop"
    fig = plot_eigenvalues(lins, tmp_path / "z.png", title=title)
    renderer = FigureCanvasAgg(fig).get_renderer()
    texts = [fig._suptitle, *(ax.title for ax in fig.axes)]
    boxes = [text.get_window_extent(renderer) for text in texts]
    page = fig.bbox
    for text, box in zip(texts, boxes):
        assert text.get_text()
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1, text
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (texts[i].get_text(), texts[j].get_text())


def dataclass_mode(mode):
    from drake_pfl.systems.pfl_controller import PflControllerParams

    return PflControllerParams(mode=mode)


def test_report_html_lists_every_scenario_with_its_verdict(tmp_path):
    claims = [
        dict(
            scenario="case_a",
            claim="c1",
            ours="o",
            paper="p",
            where="Fig. 1",
            match=True,
            verdict="matches",
            tolerance="t",
        ),
        dict(
            scenario="case_b",
            claim="c2",
            ours="o",
            paper="p",
            where="Fig. 2",
            match=False,
            verdict="differs",
            tolerance="t",
            why="the wind force model",
            evidence=["case_b/pfl_c/wrench.png"],
        ),
        dict(scenario="tracking", claim="c3", ours="o", paper="p", where="Fig. 3", match=None, checked="the RMS"),
    ]
    (tmp_path / "case_b" / "pfl_c").mkdir(parents=True)
    (tmp_path / "case_b" / "pfl_c" / "wrench.png").write_bytes(b"")
    html = report_html(tmp_path, ["case_a", "case_b", "tracking"], claims, [], 1.0, table_ii_html="<table></table>")
    for name, verdict in (("case_a", "matches"), ("case_b", "differs"), ("tracking", "no paper number")):
        assert f"<td>{name}</td>" in html and f"id='{name}'" in html
        assert verdict in html
    assert "1 match, 1 differ, 1 have no paper number" in html
    assert "the wind force model <a href='case_b/pfl_c/wrench.png'>" in html and "checked: the RMS" in html
    assert "<pre>" not in html


def test_tracking_reference_is_the_sinusoid_and_its_derivative(diagrams_dir):
    s = load_scenario(diagrams_dir / "tracking.yaml")
    r = simulate(scenario=s, t_final=2.0)
    t = r.t
    w = 2 * np.pi * s.reference_trajectory.frequency_hz
    np.testing.assert_allclose(r.x_ref[:, 0], 0.15 * np.sin(w * t), atol=1e-8)
    np.testing.assert_allclose(r.x_ref[:, 5], 0.15 * w * np.cos(w * t), atol=1e-6)
    np.testing.assert_allclose(r.x_ref[:, 3], -0.15 * np.sin(w * t), atol=1e-8)
    assert np.abs(r.q[-1, 0] - r.x_ref[-1, 0]) < 0.02  # it follows


def _constrained_figure():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), layout="constrained")
    axes = fig.subplots(2, 1)
    for ax in axes:
        ax.plot(np.linspace(0, 1, 50), np.sin(np.linspace(0, 6, 50)))
        ax.set_ylabel("a long label [rad/s]")
    fig.suptitle("a title")
    return fig


def test_save_figure_draws_once_per_file_at_the_constrained_layout(tmp_path, monkeypatch):
    """Two files of one figure cost two draws (savefig alone would draw each twice, once
    unrendered for the layout), and its axes sit where savefig's own constrained layout puts
    them: the same PNG pixels."""
    from matplotlib.figure import Figure

    from drake_pfl.io import FIGURE_DPI, save_figure

    reference = _constrained_figure()
    reference.savefig(tmp_path / "reference.png", dpi=FIGURE_DPI)  # matplotlib's way
    draws = []
    draw = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, renderer: draws.append(1) or draw(self, renderer))
    fig = _constrained_figure()
    canvas = fig.canvas
    save_figure(fig, tmp_path / "ours.png")
    save_figure(fig, tmp_path / "ours.pdf")
    assert len(draws) == 2
    assert fig.get_layout_engine() is None  # laid out once; the positions stay
    for ours, theirs in zip(fig.axes, reference.axes):
        np.testing.assert_allclose(ours.get_position().bounds, theirs.get_position().bounds, atol=1e-12)
    from PIL import Image

    a, b = (np.asarray(Image.open(tmp_path / f"{n}.png")) for n in ("ours", "reference"))
    assert a.shape == b.shape and (a == b).all()
    # The PDF beside it keeps the PNG's layout: the bytes of matplotlib's own PDF after that PNG
    # with the layout fixed (the creation date fixed too).
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")
    reference.set_layout_engine("none")
    reference.savefig(tmp_path / "reference.pdf", dpi=FIGURE_DPI)
    save_figure(fig, tmp_path / "ours_again.pdf")
    assert (tmp_path / "ours_again.pdf").read_bytes() == (tmp_path / "reference.pdf").read_bytes()
    assert fig.canvas is canvas  # the layout's Agg canvas was for the layout only


def test_save_figure_leaves_a_figure_without_layout_engine_as_it_is(tmp_path):
    from matplotlib.figure import Figure

    from drake_pfl.io import save_figure

    fig = Figure(figsize=(4, 3))
    ax = fig.subplots()
    ax.set_position([0.2, 0.2, 0.5, 0.5])
    save_figure(fig, tmp_path / "plain.png")
    assert fig.get_layout_engine() is None
    np.testing.assert_allclose(ax.get_position().bounds, (0.2, 0.2, 0.5, 0.5))


def test_a_pdf_alone_is_laid_out_by_savefig_and_a_window_figure_is_left_alone(tmp_path):
    """Only a PNG is laid out ahead (with the Agg renderer it is drawn with): a PDF saved alone
    keeps its engine (savefig lays it out with the PDF renderer), and so does a figure shown in a
    window (its canvas has a manager)."""
    from drake_pfl.io import lay_out, save_figure

    fig = _constrained_figure()
    save_figure(fig, tmp_path / "alone.pdf")
    assert fig.get_layout_engine() is not None
    windowed = _constrained_figure()
    windowed.canvas.manager = object()  # what pyplot's figure manager looks like to lay_out
    lay_out(windowed, 150)
    assert windowed.get_layout_engine() is not None


def test_a_figure_without_axes_just_loses_its_engine(tmp_path, recwarn):
    from matplotlib.figure import Figure

    from drake_pfl.io import save_figure

    fig = Figure(layout="constrained")
    fig.text(0.5, 0.5, "no axes")
    save_figure(fig, tmp_path / "empty.png")
    assert fig.get_layout_engine() is None
    assert not [w for w in recwarn if "layoutgrid" in str(w.message)]
