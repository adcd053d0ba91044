"""The mechanism: URDF MultibodyPlants of the suspended platform and its planar case.

Everything the controller, the actuation and the tests need to know about a mechanism
beyond its URDF lives in `Mechanism`: which joints are actuated (the output y) and which
are passive (q_c), and which components of the planar wrench u act on it. The frame of u
is the URDF's `wrench_frame` (the yaw-free cable frame C of CONVENTIONS section 2).
"""

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, RotationalInertia, SpatialInertia

URDF_DIR = Path(__file__).resolve().parent.parent / "urdf"

# Row of a frame's spatial-velocity Jacobian [w_x, w_y, w_z, v_x, v_y, v_z] for each
# component of the wrench u: Fx, Fy act on translation along x_C, y_C; tau_z on rotation
# about z_C.
WRENCH_COMPONENT_ROWS = {"fx": 3, "fy": 4, "tz": 2}

PLATFORM_BODY = "platform"
LOAD_BODY = "load"
WRENCH_FRAME = "wrench_frame"


@dataclasses.dataclass(frozen=True)
class Mechanism:
    """A URDF and the facts about it that the URDF cannot say."""

    name: str
    urdf: str
    # Components of u = [Fx, Fy, tau_z] that this mechanism is driven by, in order.
    wrench_components: tuple[str, ...]
    # Joint names, in the plant's generalized-coordinate order. The first
    # len(wrench_components) are the actuated outputs y = [q_a, q_b]; the rest are q_c.
    joints: tuple[str, ...]
    # For each output and passive joint, the index of the corresponding joint of the
    # full model in the paper's gain vectors (K_py, K_dy over y; K_pc, K_dc over q_c).
    gain_index_y: tuple[int, ...]
    gain_index_c: tuple[int, ...]
    # Output joints whose position error the controller wraps into [-pi, pi] (yaw).
    wrapped_joints: tuple[str, ...] = ()

    @property
    def urdf_path(self) -> Path:
        return URDF_DIR / self.urdf

    @property
    def jacobian_rows(self) -> list[int]:
        return [WRENCH_COMPONENT_ROWS[c] for c in self.wrench_components]

    @property
    def num_outputs(self) -> int:
        return len(self.wrench_components)

    @property
    def num_passive(self) -> int:
        return len(self.joints) - self.num_outputs


MECHANISMS = {
    "suspended_platform": Mechanism(
        name="suspended_platform",
        urdf="suspended_platform.urdf",
        wrench_components=("fx", "fy", "tz"),
        joints=("q1", "q2", "q3", "q4", "q5"),
        gain_index_y=(0, 1, 2),
        gain_index_c=(0, 1),
        wrapped_joints=("q3",),
    ),
    # Paper section III-C: q1 is the full model's q1, q2 the full model's q4.
    "planar_double_pendulum": Mechanism(
        name="planar_double_pendulum",
        urdf="planar_double_pendulum.urdf",
        wrench_components=("fx",),
        joints=("q1", "q2"),
        gain_index_y=(0,),
        gain_index_c=(0,),
    ),
}


def get_mechanism(name: str) -> Mechanism:
    try:
        return MECHANISMS[name]
    except KeyError:
        raise ValueError(
            f"unknown model {name!r}; allowed values: {', '.join(sorted(MECHANISMS))}"
        ) from None


def add_mechanism(plant: MultibodyPlant, mechanism: Mechanism) -> None:
    """Adds the mechanism's URDF to a plant that is not yet finalized."""
    path = mechanism.urdf_path
    if not path.is_file():
        raise FileNotFoundError(
            f"URDF {path} not found; install drake-pfl from its source tree with "
            "`pip install -e .` so that urdf/ sits beside the package"
        )
    Parser(plant).AddModels(str(path))


def make_plant(mechanism: Mechanism) -> MultibodyPlant:
    """A finalized continuous-time plant of the mechanism with its nominal parameters."""
    plant = MultibodyPlant(time_step=0.0)
    add_mechanism(plant, mechanism)
    plant.Finalize()
    _check_joint_order(plant, mechanism)
    return plant


def _check_joint_order(plant, mechanism: Mechanism) -> None:
    starts = [plant.GetJointByName(name).position_start() for name in mechanism.joints]
    if starts != list(range(len(mechanism.joints))) or plant.num_positions() != len(starts):
        raise RuntimeError(
            f"{mechanism.urdf}: joints {mechanism.joints} are not the plant's "
            "generalized coordinates in order"
        )


@dataclasses.dataclass(kw_only=True)
class PlantParameters:
    """Masses and inertias of the simulated plant; unset fields keep the URDF's nominal
    values (CONVENTIONS section 3). Lengths are fixed by the URDF."""

    platform_mass: float | None = None  # m_p [kg]
    platform_inertia: list[float] | None = None  # [I_xx, I_yy, I_zz] [kg m^2]
    load_mass: float | None = None  # m_l [kg]
    cable1_mass: float | None = None  # [kg]
    cable2_mass: float | None = None  # [kg]


def apply_plant_parameters(plant, plant_context, params: PlantParameters) -> None:
    """Writes `params` into the plant's context (the URDF keeps the nominal values)."""

    def scale_mass(body_name: str, mass: float) -> None:
        body = plant.GetBodyByName(body_name)
        M = body.default_spatial_inertia()
        body.SetSpatialInertiaInBodyFrame(
            plant_context,
            SpatialInertia(mass, M.get_com(), M.get_unit_inertia()),
        )

    if params.cable1_mass is not None:
        scale_mass("cable1", params.cable1_mass)
    if params.cable2_mass is not None:
        scale_mass("cable2", params.cable2_mass)
    if params.load_mass is not None:
        scale_mass(LOAD_BODY, params.load_mass)
    if params.platform_mass is not None or params.platform_inertia is not None:
        body = plant.GetBodyByName(PLATFORM_BODY)
        M = body.default_spatial_inertia()
        mass = M.get_mass() if params.platform_mass is None else params.platform_mass
        I = (
            np.diag(M.CalcRotationalInertia().CopyToFullMatrix3())
            if params.platform_inertia is None
            else np.asarray(params.platform_inertia, dtype=float)
        )
        body.SetSpatialInertiaInBodyFrame(
            plant_context,
            SpatialInertia.MakeFromCentralInertia(
                mass, M.get_com(), RotationalInertia(I[0], I[1], I[2])
            ),
        )


class WrenchJacobian:
    """J_u (n_u x n): maps v to [v_x along x_C, v_y along y_C, w_z about z_C] of the
    platform (rows as in `mechanism.wrench_components`), so that tau = J_u^T u.
    Construct once per plant; call with a context of that plant."""

    def __init__(self, plant, mechanism: Mechanism):
        self._plant = plant
        self._platform_frame = plant.GetBodyByName(PLATFORM_BODY).body_frame()
        self._wrench_frame = plant.GetFrameByName(WRENCH_FRAME)
        self._world_frame = plant.world_frame()
        self._rows = np.array(mechanism.jacobian_rows)
        self._p_PoPo_P = np.zeros(3)

    def __call__(self, plant_context) -> np.ndarray:
        J = self._plant.CalcJacobianSpatialVelocity(
            plant_context,
            JacobianWrtVariable.kV,
            self._platform_frame,
            self._p_PoPo_P,
            self._world_frame,
            self._wrench_frame,
        )
        return J[self._rows]


def calc_wrench_jacobian(plant, plant_context, mechanism: Mechanism) -> np.ndarray:
    """J_u of `plant` at `plant_context`; see WrenchJacobian."""
    return WrenchJacobian(plant, mechanism)(plant_context)
