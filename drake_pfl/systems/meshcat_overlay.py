"""Meshcat extras beyond the URDF's geometry (drawn by Drake's MeshcatVisualizer).

`MeshcatOverlay` draws, at its own publish rate and into the Meshcat recording when one
is running:
- an arrow for the commanded force [Fx, Fy] on the platform (in the world, from the
  yaw-free cable frame C), 1 m per `force_scale` newtons, capped at `max_arrow_length`;
- with wind (`with_wind`), a blue arrow for the wind velocity, pointing downwind onto the
  platform, 1 m per `wind_scale` m/s (its geometry exists only with wind);
- with thrusters (`thrusters`, a ThrustersConfig), one green arrow per thruster from its rotor
  hub along its thrust axis (the direction of its force on the platform, docs/thrusters.md),
  1 m per `thrust_scale` newtons, from the `thrust` input (the realized thrusts);
- a fading trail of the load's path: the last `trail_length` positions, one every
  `trail_period` seconds, kept in the system's discrete state.
"""

import numpy as np
from pydrake.common.cpp_param import List
from pydrake.common.value import Value
from pydrake.geometry import Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem

from drake_pfl.model import LOAD_BODY, PLATFORM_BODY, WRENCH_COMPONENT_ROWS, WRENCH_FRAME
from drake_pfl.systems.thrusters import ThrustersConfig, thrust_axes_P, thruster_positions_P

FORCE_COLOR = Rgba(0.85, 0.1, 0.1, 0.9)
TRAIL_COLOR = (0.95, 0.65, 0.1)
WIND_COLOR = Rgba(0.2, 0.6, 0.95, 0.8)
THRUST_COLOR = Rgba(0.15, 0.75, 0.3, 0.9)


class MeshcatOverlay(LeafSystem):
    """Input ports `body_poses` (the plant's), `wrench` (u: the held wrench, or with the thrusters on
    true state the controller's wrench at the frame's time, which they sample at each t_k), with wind
    `wind_velocity_W`, with thrusters `thrust` (N per thruster, the realized thrusts)."""

    def __init__(
        self,
        plant,
        mechanism,
        meshcat,
        *,
        with_wind=False,
        thrusters: ThrustersConfig | None = None,
        publish_period=1 / 32,
        force_scale=200.0,
        wind_scale=5.0,
        thrust_scale=40.0,
        max_arrow_length=2.5,
        trail_length=25,
        trail_period=0.1,
        prefix="overlay",
    ):
        super().__init__()
        self.set_name("meshcat_overlay")
        self._meshcat, self._prefix = meshcat, prefix
        C = plant.GetFrameByName(WRENCH_FRAME)
        self._C_body, self._X_BC = int(C.body().index()), C.GetFixedPoseInBodyFrame()
        self._load_body = int(plant.GetBodyByName(LOAD_BODY).index())
        self._platform_body = int(plant.GetBodyByName(PLATFORM_BODY).index())
        self._force_rows = [i for i, c in enumerate(mechanism.wrench_components) if WRENCH_COMPONENT_ROWS[c] in (3, 4)]
        self._force_axes = [0 if mechanism.wrench_components[i] == "fx" else 1 for i in self._force_rows]
        self._scale, self._max_length = force_scale, max_arrow_length
        self._poses = self.DeclareAbstractInputPort("body_poses", Value[List[RigidTransform]]([]))
        self._wrench = self.DeclareVectorInputPort("wrench", mechanism.num_outputs)
        self._wind = self.DeclareVectorInputPort("wind_velocity_W", 3) if with_wind else None
        self._wind_scale = wind_scale
        self._thrust = None
        if thrusters is not None:
            self._thrust = self.DeclareVectorInputPort("thrust", thrusters.count)
            self._p_PT = thruster_positions_P(thrusters)  # (N, 3) rotor hubs
            self._d_P = thrust_axes_P(thrusters)  # (N, 3) unit thrust axes
            self._thrust_scale = thrust_scale
        self._trail_length = trail_length
        self._trail_index = self.DeclareDiscreteState(np.full(3 * trail_length, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(trail_period, 0.0, self._UpdateTrail)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._Publish)
        self._arrow = f"{prefix}/force"
        arrows = [(self._arrow, FORCE_COLOR)]
        if with_wind:
            arrows.append((self.wind_path, WIND_COLOR))
        if thrusters is not None:
            arrows += [(self.thrust_path(i), THRUST_COLOR) for i in range(thrusters.count)]
        for arrow, color in arrows:
            meshcat.SetObject(f"{arrow}/shaft", Cylinder(0.02, 1.0), color)
            meshcat.SetObject(f"{arrow}/tip", Sphere(0.05), color)
        for i in range(trail_length):
            fade = 1.0 - i / trail_length
            meshcat.SetObject(
                f"{prefix}/trail/{i}", Sphere(0.025 + 0.02 * fade), Rgba(*TRAIL_COLOR, 0.15 + 0.75 * fade)
            )

    @property
    def wind_path(self) -> str:
        """The Meshcat path of the wind arrow (it exists only with wind)."""
        return f"{self._prefix}/wind"

    def thrust_path(self, i: int) -> str:
        """The Meshcat path of thruster i's arrow (it exists only with thrusters)."""
        return f"{self._prefix}/thrust/{i}"

    def get_body_poses_input_port(self):
        return self._poses

    def get_wrench_input_port(self):
        return self._wrench

    def get_wind_input_port(self):
        return self._wind

    def get_thrust_input_port(self):
        return self._thrust

    def _draw_arrow(self, path, p, d, t):
        """An arrow from p along d (its length capped)."""
        mc = self._meshcat
        length = min(np.linalg.norm(d), self._max_length)
        if length > 1e-3:
            R = RotationMatrix.MakeFromOneVector(d, 2)  # z along the arrow
            mc.SetTransform(f"{path}/shaft", RigidTransform(R, p + 0.5 * length * R.col(2)), time_in_recording=t)
            mc.SetProperty(f"{path}/shaft", "scale", [1.0, 1.0, length], time_in_recording=t)
            mc.SetTransform(f"{path}/tip", RigidTransform(p + length * R.col(2)), time_in_recording=t)
        mc.SetProperty(path, "visible", bool(length > 1e-3), time_in_recording=t)

    def _UpdateTrail(self, context, discrete_state):
        p_WL = self._poses.Eval(context)[self._load_body].translation()
        trail = context.get_discrete_state(self._trail_index).get_value()
        discrete_state.get_mutable_vector(self._trail_index).SetFromVector(np.concatenate((p_WL, trail[:-3])))

    def _Publish(self, context):
        t = context.get_time()
        poses = self._poses.Eval(context)
        X_WC = poses[self._C_body] @ self._X_BC
        u = self._wrench.Eval(context)
        f_C = np.zeros(3)
        for row, axis in zip(self._force_rows, self._force_axes):
            f_C[axis] = u[row]
        self._draw_arrow(self._arrow, X_WC.translation(), X_WC.rotation() @ f_C / self._scale, t)
        if self._wind is not None:
            # The wind arrow points downwind, ending at the platform.
            w = self._wind.Eval(context) / self._wind_scale
            self._draw_arrow(self.wind_path, X_WC.translation() - w, w, t)
        if self._thrust is not None:
            X_WP = poses[self._platform_body]
            p_WT = X_WP.translation() + self._p_PT @ X_WP.rotation().matrix().T
            d_W = self._d_P @ X_WP.rotation().matrix().T
            for i, f in enumerate(self._thrust.Eval(context)):
                self._draw_arrow(self.thrust_path(i), p_WT[i], d_W[i] * (f / self._thrust_scale), t)
        mc = self._meshcat
        trail = context.get_discrete_state(self._trail_index).get_value().reshape(-1, 3)
        for i, p in enumerate(trail):
            visible = bool(np.isfinite(p).all())
            if visible:
                mc.SetTransform(f"{self._prefix}/trail/{i}", RigidTransform(p), time_in_recording=t)
            mc.SetProperty(f"{self._prefix}/trail/{i}", "visible", visible, time_in_recording=t)
        return EventStatus.Succeeded()
