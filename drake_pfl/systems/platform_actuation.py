"""PlatformActuation: the planar wrench u applied to the simulated plant.

u = [Fx, Fy, tau_z] is expressed in the yaw-free cable frame C (CONVENTIONS section 2).
The system turns it into ExternallyAppliedSpatialForce (world frame) from the true
plant's own body poses, with Drake's `Propeller` (one "thruster" per component):

- Fx, Fy: forces along x_C and y_C at the platform's centre. C rides on cable 1 (the body
  after q2), so these thrusters sit on that body at the point coincident with the
  platform's centre. That point lies on the yaw axis q3, so the force has the same
  velocity Jacobian, and gives exactly the same generalized forces, as the force on the
  platform body at its centre (tests/test_model.py checks tau = J_u^T u); only the
  internal reaction in the q3 joint is booked differently.
- tau_z: a pure torque about z_C = z of the platform, on the platform body.

It is C++ (Drake primitives) end to end, so it costs nothing in Python at every
integrator stage, and converts to AutoDiffXd for `Linearize`.
"""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import Propeller, PropellerInfo
from pydrake.systems.framework import DiagramBuilder

from drake_pfl.model import PLATFORM_BODY, WRENCH_FRAME

# Rotation from C to a thruster frame P whose +z is the component's direction.
_R_CP = {
    "fx": RotationMatrix.MakeYRotation(np.pi / 2),  # z_P = +x_C
    "fy": RotationMatrix.MakeXRotation(-np.pi / 2),  # z_P = +y_C
}


def propeller_infos(plant, mechanism) -> list[PropellerInfo]:
    """One Drake `PropellerInfo` per component of u (the mechanism's order): what
    `MakePlatformActuation` applies (see the module docstring)."""
    C = plant.GetFrameByName(WRENCH_FRAME)
    X_BC = C.GetFixedPoseInBodyFrame()
    platform = plant.GetBodyByName(PLATFORM_BODY)
    _check_wrench_frame_on_yaw_axis(plant, C, platform)
    infos = []
    for component in mechanism.wrench_components:
        if component == "tz":
            infos.append(PropellerInfo(platform.index(), RigidTransform(), thrust_ratio=0.0, moment_ratio=1.0))
        else:
            X_BP = X_BC @ RigidTransform(_R_CP[component], np.zeros(3))
            infos.append(PropellerInfo(C.body().index(), X_BP, thrust_ratio=1.0, moment_ratio=0.0))
    return infos


def MakePlatformActuation(plant, mechanism):
    """A Diagram named `platform_actuation` with input ports `wrench` (u) and
    `body_poses` (the plant's), and output port `spatial_forces` (for the plant's
    applied_spatial_force input)."""
    builder = DiagramBuilder()
    thrusters = builder.AddNamedSystem("thrusters", Propeller(propeller_infos(plant, mechanism)))
    builder.ExportInput(thrusters.get_command_input_port(), "wrench")
    builder.ExportInput(thrusters.get_body_poses_input_port(), "body_poses")
    builder.ExportOutput(thrusters.get_spatial_forces_output_port(), "spatial_forces")
    diagram = builder.Build()
    diagram.set_name("platform_actuation")
    return diagram


def _check_wrench_frame_on_yaw_axis(plant, C, platform, samples=3):
    """The forces sit on C's body at C's origin; that is equivalent to the platform only
    if C's origin is the platform's centre and z_C its z axis at every configuration."""
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(samples):
        plant.SetPositions(context, rng.uniform(-1.0, 1.0, plant.num_positions()))
        X_WC = C.CalcPoseInWorld(context)
        X_WP = platform.EvalPoseInWorld(context)
        if not (
            np.allclose(X_WC.translation(), X_WP.translation(), atol=1e-12)
            and np.allclose(X_WC.rotation().col(2), X_WP.rotation().col(2), atol=1e-12)
        ):
            raise ValueError(
                f"{WRENCH_FRAME} must have its origin at the platform's centre and z along "
                "the platform's z axis (the yaw axis) at every configuration"
            )
