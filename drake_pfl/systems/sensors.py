"""Onboard sensing: the platform's IMU (Pixhawk 2.1: accelerometer, gyroscope,
magnetometer) and the load's IMU (MPU-9250: accelerometer, gyroscope).

Accelerometers and gyroscopes are Drake's `Accelerometer` and `Gyroscope` on the plant's
body pose, velocity and acceleration ports; the magnetometer is an `Accelerometer` at rest
(see `add_magnetometer`), so every sensor is C++.
Noise is added with Drake primitives (`_add_noise`): per sensor a seeded Gaussian `RandomSource`
(white noise) and, optionally, a second one scaled by a `Gain` and integrated by an `Integrator`
(bias random walk); one `Gain` scales the white noise of all channels, one `ConstantVectorSource`
holds their constant biases, and one `Adder` sums clean + white + bias + walk. The seeds come
from the diagram's random context (`Diagram.SetRandomContext` with the scenario's `random_seed`).

Measurement vector (sensor frames), `MEASUREMENT_LAYOUT` order:
  platform accelerometer (3, m/s^2, specific force), platform gyroscope (3, rad/s),
  platform magnetometer (3, uT), load accelerometer (3), load gyroscope (3).
"""

import dataclasses

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import RandomDistribution
from pydrake.common.cpp_param import List
from pydrake.common.value import Value
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialAcceleration_, SpatialVelocity_
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    Integrator,
    Multiplexer,
    RandomSource,
)
from pydrake.systems.scalar_conversion import TemplateSystem
from pydrake.systems.sensors import Accelerometer, Gyroscope

from drake_pfl.checks import Checker
from drake_pfl.model import LOAD_BODY, PLATFORM_BODY


@dataclasses.dataclass(kw_only=True)
class SensorNoise:
    """Noise of one 3-axis sensor, per axis (units of the sensor's reading)."""

    white_std: float = 0.0  # standard deviation of each sample
    bias: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    bias_random_walk: float = 0.0  # [unit/sqrt(s)]; 0 disables it

    def check(self, c: Checker):
        c.vector("bias", self.bias, 3, what="a 3-axis sensor")
        for name in ("white_std", "bias_random_walk"):
            value = getattr(self, name)
            c.number(name, value)
            c.require(name, value >= 0, f"must be zero or positive, got {value!r}")


@dataclasses.dataclass(kw_only=True)
class ImuConfig:
    """One IMU: mounting pose in its body, sample rate and the noise of each part."""

    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m]
    rpy: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])  # [rad]
    rate_hz: float = 1000.0
    accelerometer: SensorNoise = dataclasses.field(default_factory=SensorNoise)
    gyroscope: SensorNoise = dataclasses.field(default_factory=SensorNoise)
    magnetometer: SensorNoise | None = None  # None: this IMU has no magnetometer

    def X_BS(self) -> RigidTransform:
        return RigidTransform(RollPitchYaw(self.rpy), self.xyz)

    def check(self, c: Checker, *, controller_rate_hz: float, needs_estimator: bool):
        """`needs_estimator`: the estimator samples this IMU at the controller rate, so
        its rate must divide that rate."""
        c.vector("xyz", self.xyz, 3, what="a position")
        c.vector("rpy", self.rpy, 3, what="roll, pitch, yaw")
        c.positive("rate_hz", self.rate_hz, unit=" Hz")
        ratio = controller_rate_hz / self.rate_hz
        if needs_estimator and (abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1):
            c.fail(
                "rate_hz",
                f"must divide controller.rate_hz = {controller_rate_hz:g} (the estimator's rate), got {self.rate_hz:g}",
            )
        for kind in ("accelerometer", "gyroscope", "magnetometer"):
            noise = getattr(self, kind)
            if noise is not None:
                noise.check(c.at(kind))


# Datasheet-like white noise at a 1 kHz sample rate (noise density x sqrt(500 Hz)):
#  MPU-9250: accelerometer 300 ug/sqrt(Hz) -> 0.066 m/s^2, gyroscope 0.01 deg/s/sqrt(Hz)
#  -> 0.0039 rad/s; AK8963 magnetometer about 0.6 uT per sample. The Pixhawk 2.1's
#  ICM-20948 / MPU-9250 class parts are alike.
def _pixhawk_imu() -> ImuConfig:
    return ImuConfig(
        accelerometer=SensorNoise(white_std=0.066),
        gyroscope=SensorNoise(white_std=0.0039),
        magnetometer=SensorNoise(white_std=0.6),
    )


def _mpu9250_imu() -> ImuConfig:
    return ImuConfig(accelerometer=SensorNoise(white_std=0.066), gyroscope=SensorNoise(white_std=0.0039))


# The paper's robustness noise (section IV-C): "zero-mean Gaussian noise with a variance
# of 1 m/s^2, with the strength of the noise being 10 % of the actual signal" on the
# acceleration measurements. We read it as additive white noise of standard deviation
# 1 m/s^2 on every accelerometer axis: variance 1 (m/s^2)^2, which is about 10 % of the
# signal at rest (g = 9.81 m/s^2).
PAPER_ACCELERATION_NOISE_STD = 1.0

NOISE_PRESETS = ("datasheet", "paper", "none")


@dataclasses.dataclass(kw_only=True)
class SensorsConfig:
    # datasheet: the IMUs' own noise (below); paper: the paper's acceleration noise on
    # both accelerometers (on top of datasheet gyroscope and magnetometer noise);
    # none: noise-free readings.
    noise: str = "datasheet"
    platform_imu: ImuConfig = dataclasses.field(default_factory=_pixhawk_imu)
    load_imu: ImuConfig = dataclasses.field(default_factory=_mpu9250_imu)
    # Earth's magnetic field in the world frame [uT] (x north, z up; about Vienna:
    # 21 uT horizontal, 43 uT down).
    magnetic_field_W: list[float] = dataclasses.field(default_factory=lambda: [21.0, 0.0, -43.0])

    def check(self, c: Checker, *, controller_rate_hz: float, needs_estimator: bool):
        c.choice("noise", self.noise, NOISE_PRESETS)
        c.vector("magnetic_field_W", self.magnetic_field_W, 3, what="a field vector")
        for name in ("platform_imu", "load_imu"):
            getattr(self, name).check(
                c.at(name), controller_rate_hz=controller_rate_hz, needs_estimator=needs_estimator
            )

    def effective_imus(self) -> dict[str, ImuConfig]:
        """The IMUs with the noise preset applied."""
        imus = {"platform": self.platform_imu, "load": self.load_imu}
        if self.noise == "datasheet":
            return imus
        out = {}
        for name, imu in imus.items():
            imu = dataclasses.replace(imu)
            if self.noise == "none":
                imu.accelerometer, imu.gyroscope = SensorNoise(), SensorNoise()
                imu.magnetometer = None if imu.magnetometer is None else SensorNoise()
            elif self.noise == "paper":
                imu.accelerometer = dataclasses.replace(imu.accelerometer, white_std=PAPER_ACCELERATION_NOISE_STD)
            out[name] = imu
        return out


@dataclasses.dataclass(frozen=True)
class Channel:
    """One 3-axis sensor in the measurement vector."""

    imu: str  # platform | load
    kind: str  # accelerometer | gyroscope | magnetometer
    rate_hz: float
    noise: SensorNoise


def measurement_channels(config: SensorsConfig) -> list[Channel]:
    channels = []
    for imu_name, imu in config.effective_imus().items():
        for kind in ("accelerometer", "gyroscope", "magnetometer"):
            noise = getattr(imu, kind)
            if noise is not None:
                channels.append(Channel(imu_name, kind, imu.rate_hz, noise))
    return channels


BODY_OF_IMU = {"platform": PLATFORM_BODY, "load": LOAD_BODY}


@TemplateSystem.define("ZeroMotion_", T_list=(float, AutoDiffXd))
def ZeroMotion_(T):
    class Impl(LeafSystem_[T]):
        """Zero spatial velocities and accelerations of `num_bodies` bodies: output
        ports `body_spatial_velocities` and `body_spatial_accelerations`, in the
        plant's port types. Constant, so computed once per context."""

        def _construct(self, num_bodies, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._num_bodies = num_bodies
            nothing = {self.nothing_ticket()}
            V = Value[List[SpatialVelocity_[T]]]
            A = Value[List[SpatialAcceleration_[T]]]
            self._velocities = self.DeclareAbstractOutputPort(
                "body_spatial_velocities",
                lambda: V([]),
                lambda c, o: o.set_value([SpatialVelocity_[T].Zero()] * num_bodies),
                prerequisites_of_calc=nothing,
            )
            self._accelerations = self.DeclareAbstractOutputPort(
                "body_spatial_accelerations",
                lambda: A([]),
                lambda c, o: o.set_value([SpatialAcceleration_[T].Zero()] * num_bodies),
                prerequisites_of_calc=nothing,
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._num_bodies, converter=converter)

        def get_body_spatial_velocities_output_port(self):
            return self._velocities

        def get_body_spatial_accelerations_output_port(self):
            return self._accelerations

    return Impl


ZeroMotion = ZeroMotion_[None]


def add_magnetometer(builder, plant, body, X_BS, m_W, *, name: str, zero_motion=None):
    """A magnetometer reading a constant world field m_W in the sensor frame S,
    m_S = R_SW m_W, as Drake's C++ `Accelerometer` at rest: an accelerometer reads
    R_SW (a_WS - g_W), so with g_W = -m_W and zero motion it reads R_SW m_W (exactly:
    a_WS is an exact zero). `zero_motion`: a `ZeroMotion` to share (one is added if
    None). Returns the sensor (output port: the reading)."""
    sensor = builder.AddNamedSystem(name, Accelerometer(body, X_BS, -np.asarray(m_W, float)))
    if zero_motion is None:
        zero_motion = builder.AddNamedSystem(f"{name}_zero_motion", ZeroMotion(plant.num_bodies()))
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    builder.Connect(zero_motion.get_body_spatial_velocities_output_port(), sensor.get_body_velocities_input_port())
    builder.Connect(
        zero_motion.get_body_spatial_accelerations_output_port(), sensor.get_body_accelerations_input_port()
    )
    return sensor


def add_imus(builder, plant, config: SensorsConfig, *, with_noise: bool = True):
    """Adds the sensors (and, with_noise, their noise) to `builder`; returns the output
    port of the measurement vector (MEASUREMENT_LAYOUT order) and its channels."""
    g_W = plant.gravity_field().gravity_vector()
    channels = measurement_channels(config)
    imus = config.effective_imus()
    ports = []
    for ch in channels:
        imu = imus[ch.imu]
        body = plant.GetBodyByName(BODY_OF_IMU[ch.imu])
        name = f"{ch.imu}_{ch.kind}"
        if ch.kind == "accelerometer":
            sensor = builder.AddNamedSystem(name, Accelerometer(body, imu.X_BS(), g_W))
            builder.Connect(
                plant.get_body_spatial_accelerations_output_port(), sensor.get_body_accelerations_input_port()
            )
        elif ch.kind == "gyroscope":
            sensor = builder.AddNamedSystem(name, Gyroscope(body, imu.X_BS()))
        else:
            sensor = add_magnetometer(builder, plant, body, imu.X_BS(), config.magnetic_field_W, name=name)
        if ch.kind != "magnetometer":
            builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
            builder.Connect(plant.get_body_spatial_velocities_output_port(), sensor.get_body_velocities_input_port())
        ports.append(sensor.get_output_port())
    clean = _mux(builder, "imu_measurements", ports)
    if not with_noise:
        return clean, channels
    return _add_noise(builder, clean, channels), channels


def _mux(builder, name, ports):
    mux = builder.AddNamedSystem(name, Multiplexer([3] * len(ports)))
    for i, port in enumerate(ports):
        builder.Connect(port, mux.get_input_port(i))
    return mux.get_output_port()


def _add_noise(builder, clean, channels: list[Channel]):
    """The noisy measurement vector: clean + white + bias + bias walk, each term one vector over
    every channel (zeros where a channel has none of it), added by one `Adder`. Per channel,
    a seeded unit Gaussian `RandomSource` (3, at the channel's rate) scaled by the white-noise
    standard deviation (one `Gain` for all channels), and a second one scaled and integrated
    (an `Integrator` per channel) for the bias walk; the sources
    are added in channel order, white before walk, which fixes their seeds in the diagram's
    random context. The sum per entry is the same as a channel's own chain of Gain and Adder
    (0 + clean + white + bias + walk), to the bit."""
    n = len(channels)
    zero = None

    def zeros():
        nonlocal zero
        if zero is None:
            zero = builder.AddNamedSystem("imu_no_noise", ConstantVectorSource(np.zeros(3))).get_output_port()
        return zero

    white_ports, walk_ports = [], []
    white_std = np.zeros(3 * n)
    for i, ch in enumerate(channels):
        name, noise, period = f"{ch.imu}_{ch.kind}", ch.noise, 1.0 / ch.rate_hz
        white = walk = None
        if noise.white_std > 0:
            source = RandomSource(RandomDistribution.kGaussian, 3, period)
            white = builder.AddNamedSystem(f"{name}_white_noise", source).get_output_port()
            white_std[3 * i : 3 * i + 3] = noise.white_std
        if noise.bias_random_walk > 0:
            source = builder.AddNamedSystem(
                f"{name}_bias_walk_noise", RandomSource(RandomDistribution.kGaussian, 3, period)
            )
            # Unit-variance samples held for `period`, scaled by sigma / sqrt(period) and
            # integrated: the bias changes by sigma sqrt(period) N(0, 1) per sample.
            scale = builder.AddNamedSystem(f"{name}_bias_walk_std", Gain(noise.bias_random_walk / np.sqrt(period), 3))
            integrate = builder.AddNamedSystem(f"{name}_bias_walk", Integrator(3))
            builder.Connect(source.get_output_port(), scale.get_input_port())
            builder.Connect(scale.get_output_port(), integrate.get_input_port())
            walk = integrate.get_output_port()
        white_ports.append(white)
        walk_ports.append(walk)
    terms = [clean]
    if white_std.any():
        scale = builder.AddNamedSystem("imu_white_std", Gain(white_std))
        builder.Connect(_mux(builder, "imu_white_noise", [p or zeros() for p in white_ports]), scale.get_input_port())
        terms.append(scale.get_output_port())
    bias = np.concatenate([np.asarray(ch.noise.bias, float) for ch in channels])
    if bias.any():
        terms.append(builder.AddNamedSystem("imu_bias", ConstantVectorSource(bias)).get_output_port())
    if any(walk_ports):
        terms.append(_mux(builder, "imu_bias_walk", [p or zeros() for p in walk_ports]))
    if len(terms) == 1:
        return clean
    adder = builder.AddNamedSystem("imu_noisy_measurements", Adder(len(terms), 3 * n))
    for i, port in enumerate(terms):
        builder.Connect(port, adder.get_input_port(i))
    return adder.get_output_port()
