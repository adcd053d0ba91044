"""The interactive session: its controls exist and each does what it says."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams

from drake_pfl.apps.play import BUTTON_PUSH, BUTTON_RESET, BUTTON_STOP, BUTTON_SWITCH, PlaySession
from drake_pfl.scenario import load_scenario


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost"))


def session(meshcat, diagrams_dir, name="case_a"):
    meshcat.Delete()
    for b in meshcat.GetButtonNames():
        meshcat.DeleteButton(b)
    for s in meshcat.GetSliderNames():
        meshcat.DeleteSlider(s)
    return PlaySession(load_scenario(diagrams_dir / f"{name}.yaml"), meshcat, realtime_rate=0.0)


def advance(s, seconds):
    for _ in range(int(round(seconds / 0.05))):
        s.step()


def test_controls_exist(meshcat, diagrams_dir):
    s = session(meshcat, diagrams_dir)
    assert set(meshcat.GetButtonNames()) >= {BUTTON_SWITCH, BUTTON_PUSH, BUTTON_RESET, BUTTON_STOP}
    assert meshcat.GetSliderNames() == [
        "q1 reference [rad]",
        "q2 reference [rad]",
        "q3 reference [rad]",
        "wind speed [m/s]",
        "wind towards [deg from x]",
    ]
    assert s.poll() is True  # no clicks yet


@pytest.mark.slow  # 10 s of interactive simulation with Meshcat
def test_reference_sliders_move_the_set_point(meshcat, diagrams_dir):
    s = session(meshcat, diagrams_dir)
    meshcat.SetSliderValue("q1 reference [rad]", 0.2)
    np.testing.assert_allclose(s.reference()[:5], [0.2, 0, 0, -0.2, 0])
    advance(s, 20.0)
    q = s.state()[:5]
    assert abs(q[0] - 0.2) < 0.02 and abs(q[3] + 0.2) < 0.02


@pytest.mark.slow  # 45 s of interactive simulation with Meshcat
def test_switch_push_and_reset(meshcat, diagrams_dir):
    s = session(meshcat, diagrams_dir)
    advance(s, 15.0)  # PFL-C has settled
    assert s.mode == "pfl_c" and np.abs(s.state()[:5]).max() < 1e-2
    s.toggle_controller()
    assert s.mode == "pfl_s"
    s.push()
    advance(s, 0.5)
    assert np.abs(s.state()[:2]).max() > 1e-3  # the push (along the world x) swings q2
    advance(s, 10.0)  # standard PFL: the cable keeps swinging
    swing = []
    for _ in range(60):
        s.step()
        swing.append(s.state()[:2])
    assert np.ptp(swing, axis=0).max() > 1e-3
    s.toggle_controller()  # back to PFL-C: everything settles again
    advance(s, 20.0)
    assert np.abs(s.state()[:5]).max() < 2e-3
    s.reset()
    assert s.context.get_time() == 0.0
    np.testing.assert_allclose(s.state()[:5], [0.1, 0.2, 0.4, -0.1, -0.2])


@pytest.mark.slow  # 20 s of interactive simulation with Meshcat
def test_wind_sliders_blow_the_platform_downwind(meshcat, diagrams_dir):
    s = session(meshcat, diagrams_dir)
    advance(s, 12.0)
    meshcat.SetSliderValue("wind speed [m/s]", 10.0)
    meshcat.SetSliderValue("wind towards [deg from x]", 90.0)  # towards +y
    np.testing.assert_allclose(s.wind(), [0.0, 10.0, 0.0], atol=1e-12)
    advance(s, 8.0)
    # Blown towards +y: a positive swing q1 (about the world x) of cable 1, held small by
    # the controller, and a commanded force against it.
    assert s.state()[0] > 1e-4


def test_with_thrusters_the_selected_controllers_mixer_drives_them(meshcat, diagrams_dir):
    """Each controller of the session allocates its own wrench (its mixer); the thrusters get
    the selected one's held commands, and the switch changes which."""
    s = session(meshcat, diagrams_dir, "case_a_thrusters")
    advance(s, 0.1)
    for _ in range(2):
        s.toggle_controller()
        s.set_inputs()
        advance(s, 0.05)
        station_command = s.diagram.GetOutputPort("thrust_command").Eval(s.context)
        commands = {
            mode: s.diagram.GetSubsystemByName(f"pfl_controller_{mode}")
            .get_thrust_command_output_port()
            .Eval(s.diagram.GetSubsystemContext(s.diagram.GetSubsystemByName(f"pfl_controller_{mode}"), s.context))
            for mode in ("pfl_s", "pfl_c")
        }
        other = "pfl_c" if s.mode == "pfl_s" else "pfl_s"
        np.testing.assert_array_equal(station_command, commands[s.mode])
        assert np.abs(commands[other] - commands[s.mode]).max() > 1e-6
