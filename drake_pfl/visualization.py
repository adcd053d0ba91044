"""Meshcat extras beyond the URDF's geometry (drawn by Drake's MeshcatVisualizer).

`MeshcatOverlay` draws, at its own publish rate and into the Meshcat recording when one
is running:
- an arrow for the commanded force [Fx, Fy] on the platform (in the world, from the
  yaw-free cable frame C), 1 m per `force_scale` newtons, capped at `max_arrow_length`;
- a fading trail of the load's path: the last `trail_length` positions, one every
  `trail_period` seconds, kept in the system's discrete state.
"""

import numpy as np
from pydrake.common.cpp_param import List
from pydrake.common.value import Value
from pydrake.geometry import Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem

from drake_pfl.model import LOAD_BODY, WRENCH_FRAME, WRENCH_COMPONENT_ROWS

FORCE_COLOR = Rgba(0.85, 0.1, 0.1, 0.9)
TRAIL_COLOR = (0.95, 0.65, 0.1)


class MeshcatOverlay(LeafSystem):
    """Input ports `body_poses` (the plant's) and `wrench` (u, as applied)."""

    def __init__(self, plant, mechanism, meshcat, *, publish_period=1 / 32, force_scale=200.0,
                 max_arrow_length=2.5, trail_length=25, trail_period=0.1, prefix="overlay"):
        super().__init__()
        self._meshcat, self._prefix = meshcat, prefix
        C = plant.GetFrameByName(WRENCH_FRAME)
        self._C_body, self._X_BC = int(C.body().index()), C.GetFixedPoseInBodyFrame()
        self._load_body = int(plant.GetBodyByName(LOAD_BODY).index())
        self._force_rows = [i for i, c in enumerate(mechanism.wrench_components) if WRENCH_COMPONENT_ROWS[c] in (3, 4)]
        self._force_axes = [0 if mechanism.wrench_components[i] == "fx" else 1 for i in self._force_rows]
        self._scale, self._max_length = force_scale, max_arrow_length
        self._poses = self.DeclareAbstractInputPort("body_poses", Value[List[RigidTransform]]([]))
        self._wrench = self.DeclareVectorInputPort("wrench", mechanism.num_outputs)
        self._trail_length = trail_length
        self._trail_index = self.DeclareDiscreteState(np.full(3 * trail_length, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(trail_period, 0.0, self._UpdateTrail)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._Publish)
        self._arrow = f"{prefix}/force"
        meshcat.SetObject(f"{self._arrow}/shaft", Cylinder(0.02, 1.0), FORCE_COLOR)
        meshcat.SetObject(f"{self._arrow}/tip", Sphere(0.05), FORCE_COLOR)
        for i in range(trail_length):
            fade = 1.0 - i / trail_length
            meshcat.SetObject(f"{prefix}/trail/{i}", Sphere(0.025 + 0.02 * fade), Rgba(*TRAIL_COLOR, 0.15 + 0.75 * fade))

    def get_body_poses_input_port(self):
        return self._poses

    def get_wrench_input_port(self):
        return self._wrench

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
        f_W = X_WC.rotation() @ f_C
        magnitude = np.linalg.norm(f_W)
        length = min(magnitude / self._scale, self._max_length)
        mc = self._meshcat
        if length > 1e-3:
            R = RotationMatrix.MakeFromOneVector(f_W / magnitude, 2)  # z along the force
            p = X_WC.translation()
            mc.SetTransform(f"{self._arrow}/shaft", RigidTransform(R, p + 0.5 * length * R.col(2)), time_in_recording=t)
            mc.SetProperty(f"{self._arrow}/shaft", "scale", [1.0, 1.0, length], time_in_recording=t)
            mc.SetTransform(f"{self._arrow}/tip", RigidTransform(p + length * R.col(2)), time_in_recording=t)
        mc.SetProperty(self._arrow, "visible", bool(length > 1e-3), time_in_recording=t)
        trail = context.get_discrete_state(self._trail_index).get_value().reshape(-1, 3)
        for i, p in enumerate(trail):
            visible = bool(np.isfinite(p).all())
            if visible:
                mc.SetTransform(f"{self._prefix}/trail/{i}", RigidTransform(p), time_in_recording=t)
            mc.SetProperty(f"{self._prefix}/trail/{i}", "visible", visible, time_in_recording=t)
        return EventStatus.Succeeded()
