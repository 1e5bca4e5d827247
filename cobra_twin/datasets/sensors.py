"""Sensor models: what COBRA's IMU, encoders, current sensors, battery and mocap report.

Each model turns simulator truth into the stream a driver would log, with the noise,
bias, quantization and timing of the real part, every draw from ``np.random.default_rng``:

- IMU (BMI055 on the RealSense D435i), 200 Hz, ``camera_imu_optical_frame`` (x right,
  y down, z forward): specific force (gravity included) and body rate, white noise, bias
  random walk plus a turn-on bias, and a small camera-IMU time offset.
- Dynamixel XH540 encoders (4096 counts per turn, on the output shaft), velocity register
  (0.229 rev/min LSB), present current from the joint torque through the servo model
  (gear friction included) plus noise, in 2.69 mA steps.
- Battery: one 4S LiPo (Tattu 850 mAh) per module, open-circuit voltage falling with the
  charge drawn, sagging with the pack current through its internal resistance.
- Motion capture (rigid lab trials only): head_link pose at 120 Hz with mm noise.

The truth comes in as a :class:`TruthTrajectory` (head pose, twist) and joint arrays;
this module does not know the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.datasets.recording import BatteryStream, ImuStream, JointStateStream, PoseStream
from cobra_twin.errors import DatasetError
from cobra_twin.model.servo import ServoModel

G_WORLD_MPS2: NDArray[np.float64] = np.array([0.0, 0.0, -GRAVITY_MPS2])  # world z up


class TruthTrajectory(NamedTuple):
    """Head truth from the simulator, sampled at the simulator's log rate.

    Attributes
    ----------
    t_s : (N,) s since trial start, strictly increasing.
    position_m : (N, 3) head_link origin in the world (z up), m.
    quat_xyzw : (N, 4) head_link orientation in the world.
    velocity_mps : (N, 3) head_link origin velocity, world frame, m/s.
    omega_radps : (N, 3) head angular velocity, world frame, rad/s.
    """

    t_s: NDArray[np.float64]
    position_m: NDArray[np.float64]
    quat_xyzw: NDArray[np.float64]
    velocity_mps: NDArray[np.float64]
    omega_radps: NDArray[np.float64]

    def rotation(self, t_s: NDArray[np.float64]) -> Rotation:
        """World-from-head rotations at ``t_s`` (slerp between samples)."""
        return Slerp(self.t_s, Rotation.from_quat(self.quat_xyzw))(np.clip(t_s, self.t_s[0], self.t_s[-1]))

    def interp(self, column: NDArray[np.float64], t_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Linear interpolation of an (N, k) column at ``t_s`` -> (M, k)."""
        return np.stack([np.interp(t_s, self.t_s, column[:, j]) for j in range(column.shape[1])], axis=1)


def to_ns(t0_ns: int, t_s: NDArray[np.float64]) -> NDArray[np.int64]:
    """Trial-clock seconds -> int64 ns stamps (rounded to the ns)."""
    return np.int64(t0_ns) + np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)


def sample_times(t_end_s: float, rate_hz: float, t_start_s: float = 0.0) -> NDArray[np.float64]:
    """Regular sample instants ``t_start + k / rate`` inside ``[t_start, t_end]``, s."""
    n = int(math.floor((t_end_s - t_start_s) * rate_hz + 1e-9)) + 1
    return t_start_s + np.arange(n) / rate_hz


# --- IMU -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImuConfig:
    """BMI055 (D435i) noise and timing; continuous-time densities as in Kalibr's convention.

    Attributes
    ----------
    rate_hz : sample rate (the ROS wrapper's unified 200 Hz stream).
    accel_noise_density : white noise, m/s^2/sqrt(Hz) (BMI055 datasheet 150 ug/sqrt(Hz)
        = 1.5e-3; 2.0e-3 allows for the board).
    accel_bias_rw : bias random walk, m/s^3/sqrt(Hz).
    accel_bias_init_std : turn-on bias per axis, m/s^2 (1 sigma).
    gyro_noise_density : white noise, rad/s/sqrt(Hz) (BMI055: 0.014 deg/s/sqrt(Hz) = 2.4e-4).
    gyro_bias_rw : bias random walk, rad/s^2/sqrt(Hz).
    gyro_bias_init_std : turn-on bias per axis, rad/s (1 sigma).
    time_offset_s : IMU stamp minus true sample time (the IMU clock runs this far ahead of
        the camera clock; Kalibr finds a few ms on D435i units).
    """

    rate_hz: float = 200.0
    accel_noise_density: float = 2.0e-3
    accel_bias_rw: float = 3.0e-4
    accel_bias_init_std: float = 0.03
    gyro_noise_density: float = 2.4e-4
    gyro_bias_rw: float = 2.0e-5
    gyro_bias_init_std: float = 2.0e-3
    time_offset_s: float = 0.003

    def noiseless(self) -> ImuConfig:
        """The same IMU without noise or bias (timing kept): a reference for tests."""
        return ImuConfig(self.rate_hz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self.time_offset_s)


class ImuKinematics(NamedTuple):
    """Exact motion of the IMU point at given instants (world z up, IMU optical frame)."""

    position_m: NDArray[np.float64]  # (M, 3) world
    velocity_mps: NDArray[np.float64]  # (M, 3) world
    R_world_imu: NDArray[np.float64]  # (M, 3, 3)
    specific_force_mps2: NDArray[np.float64]  # (M, 3) IMU frame
    omega_radps: NDArray[np.float64]  # (M, 3) IMU frame


def imu_kinematics(truth: TruthTrajectory, T_head_imu: NDArray[np.float64], t_s: NDArray[np.float64]
                   ) -> ImuKinematics:
    """Exact IMU-point motion at ``t_s`` from the head truth and the IMU mounting (4, 4).

    Both vectors are means over one sample period ``[t - h, t + h]``, ``2h = 1 / 200 Hz``, as
    the sensor's own low-pass gives (contact impacts at the simulator rate are not aliased
    into the 200 Hz stream): the acceleration is ``(v(t+h) - v(t-h)) / 2h``, the rate is
    the rotation vector of ``R(t-h)^T R(t+h)`` over ``2h`` (a delta-angle gyro). So a
    strapdown integration of the samples reproduces the velocity and attitude changes.
    """
    r_head = T_head_imu[:3, 3]
    R_head_imu = T_head_imu[:3, :3]

    def vel(t: NDArray[np.float64]) -> NDArray[np.float64]:
        R = truth.rotation(t).as_matrix()
        w = truth.interp(truth.omega_radps, t)
        return truth.interp(truth.velocity_mps, t) + np.cross(w, R @ r_head)

    h = 0.5 / 200.0
    R_wh = truth.rotation(t_s).as_matrix()
    R_wi = R_wh @ R_head_imu
    a_world = (vel(t_s + h) - vel(t_s - h)) / (2.0 * h)
    f_imu = np.einsum("nji,nj->ni", R_wi, a_world - G_WORLD_MPS2)
    w_head = (truth.rotation(t_s - h).inv() * truth.rotation(t_s + h)).as_rotvec() / (2.0 * h)
    w_imu = w_head @ R_head_imu  # R_head_imu^T w, row-wise
    p = truth.interp(truth.position_m, t_s) + R_wh @ r_head
    return ImuKinematics(p, vel(t_s), R_wi, f_imu, w_imu)


def _bias_walk(rng: np.random.Generator, n: int, dt: float, init_std: float, rw: float) -> NDArray[np.float64]:
    b0 = rng.normal(0.0, init_std, 3)
    steps = rng.normal(0.0, rw * math.sqrt(dt), (n, 3))
    steps[0] = 0.0
    return b0 + np.cumsum(steps, axis=0)


def simulate_imu(truth: TruthTrajectory, T_head_imu: NDArray[np.float64], config: ImuConfig,
                 t0_ns: int, seed: int, t_end_s: float | None = None) -> ImuStream:
    """The ``/camera/imu`` stream: (specific force, rate) + bias + white noise.

    Sample ``k`` (k >= 1) is taken at true time ``k / rate`` (s since start) and stamped
    ``t0_ns + (k / rate + time_offset_s)``. Discrete white-noise std is
    ``density * sqrt(rate)``; the bias walks by ``rw * sqrt(1 / rate)`` per sample.
    """
    end = float(truth.t_s[-1] if t_end_s is None else t_end_s)
    # from the second period on: the first would need the state before the start
    t = sample_times(end - 0.5 / config.rate_hz, config.rate_hz, t_start_s=1.0 / config.rate_hz)
    kin = imu_kinematics(truth, T_head_imu, t)
    rng = np.random.default_rng(seed)
    dt = 1.0 / config.rate_hz
    n = t.size
    sd_a = config.accel_noise_density * math.sqrt(config.rate_hz)
    sd_g = config.gyro_noise_density * math.sqrt(config.rate_hz)
    accel = kin.specific_force_mps2 + _bias_walk(rng, n, dt, config.accel_bias_init_std, config.accel_bias_rw)
    gyro = kin.omega_radps + _bias_walk(rng, n, dt, config.gyro_bias_init_std, config.gyro_bias_rw)
    accel = accel + rng.normal(0.0, sd_a, (n, 3)) if sd_a > 0 else accel
    gyro = gyro + rng.normal(0.0, sd_g, (n, 3)) if sd_g > 0 else gyro
    return ImuStream(t_ns=to_ns(t0_ns, t + config.time_offset_s), accel_mps2=accel, gyro_radps=gyro,
                     accel_var_m2ps4=sd_a**2, gyro_var_rad2ps2=sd_g**2)


# --- joints, current, battery --------------------------------------------------------------------


@dataclass(frozen=True)
class JointSensorConfig:
    """Dynamixel bus readings.

    Attributes
    ----------
    rate_hz : ``/joint_states`` rate.
    counts_per_turn : absolute encoder resolution (XH540: 4096).
    velocity_lsb_radps : present-velocity register step (0.229 rev/min).
    current_noise_std_a : current-sense noise before quantization, A (1 sigma).
    """

    rate_hz: float = 100.0
    counts_per_turn: int = 4096
    velocity_lsb_radps: float = 0.229 * 2.0 * math.pi / 60.0
    current_noise_std_a: float = 0.012


def quantize(x: NDArray[np.float64], lsb: float) -> NDArray[np.float64]:
    """Round to the nearest multiple of ``lsb``."""
    return np.rint(np.asarray(x, dtype=np.float64) / lsb) * lsb


def present_current_a(servo: ServoModel, motor_torque_nm: NDArray[np.float64], shaft_radps: NDArray[np.float64],
                      v_bus_v: float | NDArray[np.float64]) -> NDArray[np.float64]:
    """True present current (N, J), A, of a motor making ``motor_torque_nm`` (= kt i, the gear
    friction inside), bounded by what the bus voltage can drive at the shaft speed."""
    i_a = np.asarray(motor_torque_nm, dtype=np.float64) / servo.params.array("kt_nm_per_a")
    return servo.clip_current(i_a, shaft_radps, v_bus_v)


def current_from_joint_torque(servo: ServoModel, tau_nm: NDArray[np.float64], dq_radps: NDArray[np.float64],
                              v_bus_v: float | NDArray[np.float64]) -> NDArray[np.float64]:
    """True present current (N, J), A, for a joint torque through the servo model (friction
    added): ``(tau + friction(dq)) / kt``, for a servo without play or shaft dynamics."""
    return servo.current_from_torque(tau_nm, dq_radps, v_bus_v)


def simulate_joint_states(t_s: NDArray[np.float64], q_rad: NDArray[np.float64], dq_radps: NDArray[np.float64],
                          current_a: NDArray[np.float64], config: JointSensorConfig, t0_ns: int, seed: int,
                          current_lsb_a: float = 2.69e-3) -> JointStateStream:
    """``/joint_states`` from the servo's true shaft state and current ((N, J) at ``t_s``).

    Position: the encoder count (``counts_per_turn``). Velocity: the register step.
    Effort: the present current plus Gaussian noise, in ``current_lsb_a`` steps (2.69 mA).
    """
    rng = np.random.default_rng(seed)
    lsb_q = 2.0 * math.pi / config.counts_per_turn
    i_a = np.asarray(current_a, dtype=np.float64)
    i_a = i_a + rng.normal(0.0, config.current_noise_std_a, i_a.shape)
    return JointStateStream(
        t_ns=to_ns(t0_ns, t_s),
        position_rad=quantize(q_rad, lsb_q),
        velocity_radps=quantize(dq_radps, config.velocity_lsb_radps),
        effort_a=quantize(i_a, current_lsb_a),
    )


@dataclass(frozen=True)
class BatteryConfig:
    """One Tattu 850 mAh 4S pack per module (paper, "Hardware Design").

    Attributes
    ----------
    capacity_ah : pack capacity.
    soc_start : state of charge at the trial start (0..1).
    r_internal_ohm : pack + wiring resistance (150C cells: ~8 mOhm per cell, plus leads).
    quiescent_a : regulator and electronics draw of a body module, A.
    head_extra_a : Jetson Orin NX + RealSense on the head pack, A.
    noise_std_v : voltage reading noise, V.
    rate_hz : ``/battery_state`` rate.
    """

    capacity_ah: float = 0.85
    soc_start: float = 0.9
    r_internal_ohm: float = 0.06
    quiescent_a: float = 0.05
    head_extra_a: float = 1.2
    noise_std_v: float = 0.005
    rate_hz: float = 10.0


def lipo_ocv_v(soc: NDArray[np.float64], cells: int = 4) -> NDArray[np.float64]:
    """Open-circuit voltage of a LiPo pack vs state of charge (piecewise-linear cell curve)."""
    soc_pts = np.array([0.0, 0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 0.9, 1.0])
    cell_v = np.array([3.30, 3.50, 3.60, 3.70, 3.77, 3.85, 3.97, 4.06, 4.20])
    result: NDArray[np.float64] = cells * np.interp(soc, soc_pts, cell_v)
    return result


def pack_voltage_v(t_s: NDArray[np.float64], pack_current_a: NDArray[np.float64], config: BatteryConfig
                   ) -> NDArray[np.float64]:
    """Noise-free mean pack voltage (N,) from the mean pack current (N,) A at rows ``t_s``."""
    charge_ah = np.concatenate([[0.0], np.cumsum(0.5 * (pack_current_a[1:] + pack_current_a[:-1])
                                                 * np.diff(t_s))]) / 3600.0
    soc = np.clip(config.soc_start - charge_ah / config.capacity_ah, 0.0, 1.0)
    return lipo_ocv_v(soc) - config.r_internal_ohm * pack_current_a


def mean_pack_current_a(p_elec_w: NDArray[np.float64], v_pack_v: float | NDArray[np.float64],
                        config: BatteryConfig, n_modules: int) -> NDArray[np.float64]:
    """Mean current per pack (N,), A: servo electrical power (N, J) over the pack voltage
    (each body module's pack feeds its servo), plus the quiescent and head loads."""
    servo_a = np.sum(p_elec_w, axis=1) / np.asarray(v_pack_v)
    result: NDArray[np.float64] = (servo_a + n_modules * config.quiescent_a + config.head_extra_a) / n_modules
    return result


def simulate_battery(t_s: NDArray[np.float64], v_pack_v: NDArray[np.float64], config: BatteryConfig,
                     t0_ns: int, seed: int) -> BatteryStream:
    """``/battery_state`` at ``config.rate_hz`` from the noise-free pack voltage at rows ``t_s``."""
    rng = np.random.default_rng(seed)
    t = sample_times(float(t_s[-1]), config.rate_hz)
    v = np.interp(t, t_s, v_pack_v) + rng.normal(0.0, config.noise_std_v, t.size)
    return BatteryStream(t_ns=to_ns(t0_ns, t), voltage_v=v)


# --- motion capture ------------------------------------------------------------------------------


@dataclass(frozen=True)
class MocapConfig:
    """Motion capture of the head's marker body (rigid lab trials only).

    Attributes
    ----------
    rate_hz : 120 Hz (OptiTrack/Vicon default).
    position_noise_std_m : per-axis position noise (1 mm).
    angle_noise_std_rad : per-axis small-angle orientation noise (0.2 deg).
    """

    rate_hz: float = 120.0
    position_noise_std_m: float = 1.0e-3
    angle_noise_std_rad: float = math.radians(0.2)


def simulate_mocap(truth: TruthTrajectory, config: MocapConfig, t0_ns: int, seed: int) -> PoseStream:
    """``/mocap/pose``: the head_link pose in the world with Gaussian position and angle noise."""
    if config.rate_hz <= 0:
        raise DatasetError(f"mocap rate {config.rate_hz} Hz must be > 0")
    rng = np.random.default_rng(seed)
    t = sample_times(float(truth.t_s[-1]), config.rate_hz)
    pos = truth.interp(truth.position_m, t) + rng.normal(0.0, config.position_noise_std_m, (t.size, 3))
    rot = truth.rotation(t) * Rotation.from_rotvec(rng.normal(0.0, config.angle_noise_std_rad, (t.size, 3)))
    q = rot.as_quat()  # scipy order (x, y, z, w)
    q = q * np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return PoseStream(t_ns=to_ns(t0_ns, t), position_m=pos, quat_xyzw=q)
