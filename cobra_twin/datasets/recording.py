"""The neutral, in-memory description of one synthetic trial, before any log format.

The sensor models fill a :class:`TrialRecording`; the writers (``mcap_writer``,
``bag_export``) turn it into the robot's own log formats (field-log contract v1).
Every stamp is int64 nanoseconds on the trial clock; every array is SI, radians.
Images are never all held in memory: :class:`StereoSequence` renders them on demand.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import DatasetError
from cobra_twin.model.spec import joint_names, link_names

#: Keys of the ``cobra_trial`` metadata record (field-log contract, "Trial metadata").
TRIAL_METADATA_KEYS: tuple[str, ...] = (
    "trial_id",
    "terrain",
    "gait",
    "amp_yaw_deg",
    "amp_pitch_deg",
    "freq_hz",
    "date",
    "notes",
)

#: Default frame ids of the RealSense D435i ROS 2 wrapper and the robot.
HEAD_FRAME = "head_link"
WORLD_FRAME = "world"
IMU_FRAME = "camera_imu_optical_frame"
LEFT_FRAME = "camera_infra1_optical_frame"
RIGHT_FRAME = "camera_infra2_optical_frame"
_LINK_NAMES = link_names()  # ContactStream default: its field of that name hides the function


class ImuStream(NamedTuple):
    """Head IMU samples in ``frame_id`` (RealSense optical IMU frame: x right, y down, z forward).

    Attributes
    ----------
    t_ns : (N,) int64, strictly increasing sample stamps.
    accel_mps2 : (N, 3) float64 specific force in m/s^2 (gravity included: at rest ~ +9.81 up).
    gyro_radps : (N, 3) float64 angular velocity in rad/s.
    frame_id : frame of both vectors.
    accel_var_m2ps4, gyro_var_rad2ps2 : per-axis noise variance written to the message
        covariance diagonals (the orientation is not measured: its covariance[0] is -1).
    """

    t_ns: NDArray[np.int64]
    accel_mps2: NDArray[np.float64]
    gyro_radps: NDArray[np.float64]
    frame_id: str = IMU_FRAME
    accel_var_m2ps4: float = 0.0
    gyro_var_rad2ps2: float = 0.0


class JointStateStream(NamedTuple):
    """Dynamixel bus readings, one row per sample, one column per joint (``names`` order).

    Attributes
    ----------
    t_ns : (N,) int64 stamps.
    position_rad : (N, J) float64 encoder angles, rad.
    velocity_radps : (N, J) float64 joint rates, rad/s.
    effort_a : (N, J) float64 servo present current, A (what the bus reports as effort).
    names : J joint names, ``joint_01`` (next to the head) .. ``joint_11``.
    """

    t_ns: NDArray[np.int64]
    position_rad: NDArray[np.float64]
    velocity_radps: NDArray[np.float64]
    effort_a: NDArray[np.float64]
    names: tuple[str, ...] = joint_names()


class JointCommandStream(NamedTuple):
    """Goal positions sent to the servos: ``t_ns`` (N,) int64, ``position_rad`` (N, J) rad."""

    t_ns: NDArray[np.int64]
    position_rad: NDArray[np.float64]
    names: tuple[str, ...] = joint_names()


class BatteryStream(NamedTuple):
    """Pack voltage: ``t_ns`` (N,) int64, ``voltage_v`` (N,) float64 in V (4S LiPo, ~14.8 V)."""

    t_ns: NDArray[np.int64]
    voltage_v: NDArray[np.float64]
    frame_id: str = ""


class PoseStream(NamedTuple):
    """Poses of ``child_frame_id`` in ``frame_id`` (e.g. head_link in world).

    Attributes
    ----------
    t_ns : (N,) int64 stamps.
    position_m : (N, 3) float64 position of the child origin in the parent frame, m.
    quat_xyzw : (N, 4) float64 unit quaternions rotating child into parent, (x, y, z, w) order.
    """

    t_ns: NDArray[np.int64]
    position_m: NDArray[np.float64]
    quat_xyzw: NDArray[np.float64]
    frame_id: str = WORLD_FRAME
    child_frame_id: str = HEAD_FRAME


class ContactStream(NamedTuple):
    """Per-link contact truth from the simulator.

    Attributes
    ----------
    t_ns : (N,) int64 stamps.
    in_contact : (N, L) bool, link touches the ground.
    normal_force_n : (N, L) float64 summed normal contact force on the link, N (>= 0).
    link_names : L link names, ``link_00`` (head) .. ``link_11`` (tail).
    """

    t_ns: NDArray[np.int64]
    in_contact: NDArray[np.bool_]
    normal_force_n: NDArray[np.float64]
    link_names: tuple[str, ...] = _LINK_NAMES
    frame_id: str = WORLD_FRAME


class PointStream(NamedTuple):
    """Points in ``frame_id``: ``t_ns`` (N,) int64, ``position_m`` (N, 3) float64, m.

    The whole-body centre of mass in the world frame (``/groundtruth/com``).
    """

    t_ns: NDArray[np.int64]
    position_m: NDArray[np.float64]
    frame_id: str = WORLD_FRAME


class JointTruthStream(NamedTuple):
    """True servo state per joint (``/groundtruth/joint_states``), one column per joint.

    Attributes
    ----------
    t_ns : (N,) int64 stamps.
    position_rad : (N, J) float64 true link angle, rad (behind the play and the housing spring).
    velocity_radps : (N, J) float64 true link rate, rad/s.
    effort_nm : (N, J) float64 torque the link receives from its servo, N m. Mechanical power
        truth: ``sum_j |effort_j * velocity_j|``, W.
    names : J joint names, ``joint_01`` .. ``joint_11``.
    """

    t_ns: NDArray[np.int64]
    position_rad: NDArray[np.float64]
    velocity_radps: NDArray[np.float64]
    effort_nm: NDArray[np.float64]
    names: tuple[str, ...] = joint_names()


class GroundTruth(NamedTuple):
    """Simulator truth written under ``/groundtruth/`` (for scoring only).

    ``com`` and ``joint_states`` are optional for hand-made recordings; a generated trial
    always has them, and the writers write whatever is present.
    """

    head_pose: PoseStream
    contacts: ContactStream
    com: PointStream | None = None
    joint_states: JointTruthStream | None = None


class StaticTransform(NamedTuple):
    """One ``/tf_static`` entry: pose of ``child`` in ``parent``.

    ``translation_m`` (3,) m and ``quat_xyzw`` (4,) map child coordinates into parent ones.
    """

    parent: str
    child: str
    translation_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]


class CameraCalibration(NamedTuple):
    """Rectified stereo pair (both cameras share ``K``; right is ``baseline_m`` along +x_left).

    Attributes
    ----------
    width, height : image size, px.
    K : (3, 3) float64 intrinsics of the rectified images, px.
    baseline_m : stereo baseline, m (D435i: 0.050).
    left_frame_id, right_frame_id : optical frames (x right, y down, z forward).
    """

    width: int
    height: int
    K: NDArray[np.float64]
    baseline_m: float
    left_frame_id: str = LEFT_FRAME
    right_frame_id: str = RIGHT_FRAME


class StereoFrame(NamedTuple):
    """One rectified stereo pair; left and right share ``t_ns``; uint8 (H, W) mono8 images."""

    t_ns: int
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]


@dataclass(frozen=True)
class StereoSequence:
    """A lazy, re-iterable sequence of stereo pairs.

    Each ``iter()`` calls ``make_frames()`` afresh, so a writer can walk the frames once
    without ever holding all images. The stamps are known up front (``t_ns``) so writers can
    plan camera_info and interleaving; iteration checks that the frames match them.

    Attributes
    ----------
    t_ns : (F,) int64 strictly increasing frame stamps.
    make_frames : zero-argument callable returning an iterable of :class:`StereoFrame`
        in ``t_ns`` order, each image uint8 of shape ``(height, width)``.
    """

    t_ns: NDArray[np.int64]
    make_frames: Callable[[], Iterable[StereoFrame]]

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_ns", _stamps(self.t_ns, "stereo"))

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def __iter__(self) -> Iterator[StereoFrame]:
        return _checked_frames(self.make_frames(), self.t_ns)

    @classmethod
    def from_arrays(
        cls, t_ns: NDArray[np.int64], left: NDArray[np.uint8], right: NDArray[np.uint8]
    ) -> StereoSequence:
        """Wrap in-memory (F, H, W) image stacks (for tests and small samples)."""
        stamps = _stamps(t_ns, "stereo")
        left_c, right_c = np.asarray(left), np.asarray(right)
        if left_c.shape != right_c.shape or left_c.ndim != 3 or left_c.shape[0] != stamps.size:
            raise DatasetError(
                f"stereo arrays: left {left_c.shape} and right {right_c.shape} must both be "
                f"(F={stamps.size}, H, W)"
            )

        def frames() -> Iterator[StereoFrame]:
            for i, t in enumerate(stamps):
                yield StereoFrame(int(t), left_c[i], right_c[i])

        return cls(stamps, frames)


def _checked_frames(frames: Iterable[StereoFrame], t_ns: NDArray[np.int64]) -> Iterator[StereoFrame]:
    n = 0
    for frame in frames:
        if n >= t_ns.size or int(frame.t_ns) != int(t_ns[n]):
            expected = int(t_ns[n]) if n < t_ns.size else "none (too many frames)"
            raise DatasetError(f"stereo frame {n}: stamp {frame.t_ns} ns, expected {expected}")
        left, right = np.asarray(frame.left), np.asarray(frame.right)
        if left.dtype != np.uint8 or right.dtype != np.uint8 or left.ndim != 2 or left.shape != right.shape:
            raise DatasetError(
                f"stereo frame {n}: left {left.dtype}{left.shape}, right {right.dtype}{right.shape}; "
                "both must be uint8 (H, W) of the same shape"
            )
        yield StereoFrame(int(frame.t_ns), left, right)
        n += 1
    if n != t_ns.size:
        raise DatasetError(f"stereo: factory gave {n} frames, t_ns announces {t_ns.size}")


@dataclass(frozen=True)
class TrialRecording:
    """Everything one trial's log holds, format-neutral.

    Attributes
    ----------
    metadata : ``cobra_trial`` string map with every key of :data:`TRIAL_METADATA_KEYS`.
    imu : head IMU, ~200 Hz, ``camera_imu_optical_frame``, specific force.
    joint_states : encoders/currents, ~100 Hz, effort = present current (A).
    joint_commands : goal positions, ~100 Hz.
    battery : pack voltage, 1-10 Hz.
    camera : rectified stereo calibration.
    tf_static : static transforms (head_link->infra1, head_link->imu, infra1->infra2).
    stereo : lazy stereo pairs, ~15 Hz, sized ``(camera.height, camera.width)``; None for a
        camera-less run (no image or camera_info topics: quick dynamics-only logs, not a
        complete contract log).
    groundtruth : exact head pose (world), link contacts, whole-body centre of mass (world)
        and servo truth (shaft angle, rate, output torque) at the simulator rate.
    mocap : head_link pose in world with mocap noise, ~120 Hz; None for sand trials.
    extra : optional string map of generation details (seeds, perturbation parameters), written
        as a second MCAP metadata record ``cobra_generation``; not part of the contract.
    """

    metadata: Mapping[str, str]
    imu: ImuStream
    joint_states: JointStateStream
    joint_commands: JointCommandStream
    battery: BatteryStream
    camera: CameraCalibration
    tf_static: tuple[StaticTransform, ...]
    stereo: StereoSequence | None
    groundtruth: GroundTruth
    mocap: PoseStream | None = None
    extra: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "metadata", _metadata(self.metadata))
        object.__setattr__(self, "extra", MappingProxyType(dict(self.extra)))
        object.__setattr__(self, "imu", _imu(self.imu))
        object.__setattr__(self, "joint_states", _joint_states(self.joint_states))
        object.__setattr__(self, "joint_commands", _joint_commands(self.joint_commands))
        object.__setattr__(self, "battery", _battery(self.battery))
        object.__setattr__(self, "camera", _camera(self.camera))
        object.__setattr__(self, "tf_static", _tf_static(self.tf_static))
        if self.stereo is not None and not isinstance(self.stereo, StereoSequence):
            raise DatasetError("stereo must be a StereoSequence (lazy factory of StereoFrame) or None")
        gt = self.groundtruth
        object.__setattr__(self, "groundtruth", GroundTruth(
            _pose(gt.head_pose, "groundtruth head_pose"), _contacts(gt.contacts),
            None if gt.com is None else _points(gt.com, "groundtruth com"),
            None if gt.joint_states is None else _joint_truth(gt.joint_states)))
        if self.mocap is not None:
            object.__setattr__(self, "mocap", _pose(self.mocap, "mocap"))

    @property
    def duration_s(self) -> float:
        """Span of the IMU stream, s."""
        return float(self.imu.t_ns[-1] - self.imu.t_ns[0]) * 1e-9


# --- validation helpers: each returns a normalised copy and raises DatasetError -------------


def _stamps(t_ns: NDArray[np.int64], what: str) -> NDArray[np.int64]:
    raw: NDArray[Any] = np.asarray(t_ns)  # any dtype until checked
    if raw.ndim != 1 or raw.size == 0:
        raise DatasetError(f"{what}: t_ns must be a non-empty 1-D array, got shape {raw.shape}")
    if not np.issubdtype(raw.dtype, np.integer):
        raise DatasetError(f"{what}: t_ns must be integer nanoseconds, got dtype {raw.dtype}")
    arr = raw.astype(np.int64)
    if arr[0] < 0 or np.any(np.diff(arr) <= 0):
        raise DatasetError(f"{what}: t_ns must be >= 0 and strictly increasing")
    return arr


def _matrix(a: NDArray[np.generic], n: int, cols: int, what: str) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != (n, cols):
        raise DatasetError(f"{what}: shape {arr.shape}, expected ({n}, {cols})")
    if not np.all(np.isfinite(arr)):
        raise DatasetError(f"{what}: contains non-finite values")
    return arr


def _metadata(meta: Mapping[str, str]) -> Mapping[str, str]:
    missing = [k for k in TRIAL_METADATA_KEYS if k not in meta]
    if missing:
        raise DatasetError(f"cobra_trial metadata lacks keys {missing}; required {list(TRIAL_METADATA_KEYS)}")
    bad = [k for k, v in meta.items() if not isinstance(k, str) or not isinstance(v, str)]
    if bad:
        raise DatasetError(f"cobra_trial metadata values must be strings; not so for {bad}")
    return MappingProxyType(dict(meta))


def _imu(s: ImuStream) -> ImuStream:
    t = _stamps(s.t_ns, "imu")
    return s._replace(
        t_ns=t,
        accel_mps2=_matrix(s.accel_mps2, t.size, 3, "imu accel_mps2"),
        gyro_radps=_matrix(s.gyro_radps, t.size, 3, "imu gyro_radps"),
    )


def _names(names: tuple[str, ...], what: str) -> tuple[str, ...]:
    out = tuple(str(n) for n in names)
    if len(set(out)) != len(out) or not out:
        raise DatasetError(f"{what}: names must be unique and non-empty, got {out}")
    return out


def _joint_states(s: JointStateStream) -> JointStateStream:
    t = _stamps(s.t_ns, "joint_states")
    names = _names(s.names, "joint_states")
    j = len(names)
    return s._replace(
        t_ns=t,
        names=names,
        position_rad=_matrix(s.position_rad, t.size, j, "joint_states position_rad"),
        velocity_radps=_matrix(s.velocity_radps, t.size, j, "joint_states velocity_radps"),
        effort_a=_matrix(s.effort_a, t.size, j, "joint_states effort_a"),
    )


def _joint_commands(s: JointCommandStream) -> JointCommandStream:
    t = _stamps(s.t_ns, "joint_commands")
    names = _names(s.names, "joint_commands")
    return s._replace(t_ns=t, names=names, position_rad=_matrix(s.position_rad, t.size, len(names), "joint_commands"))


def _battery(s: BatteryStream) -> BatteryStream:
    t = _stamps(s.t_ns, "battery")
    v = np.asarray(s.voltage_v, dtype=np.float64)
    if v.shape != t.shape or not np.all(np.isfinite(v)):
        raise DatasetError(f"battery voltage_v: shape {v.shape}, expected ({t.size},), finite")
    return s._replace(t_ns=t, voltage_v=v)


def _pose(s: PoseStream, what: str) -> PoseStream:
    t = _stamps(s.t_ns, what)
    q = _matrix(s.quat_xyzw, t.size, 4, f"{what} quat_xyzw")
    norm = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-6):
        raise DatasetError(f"{what} quat_xyzw: not unit quaternions (max |norm-1| {np.max(np.abs(norm - 1)):.2e})")
    return s._replace(t_ns=t, position_m=_matrix(s.position_m, t.size, 3, f"{what} position_m"), quat_xyzw=q)


def _points(s: PointStream, what: str) -> PointStream:
    t = _stamps(s.t_ns, what)
    return s._replace(t_ns=t, position_m=_matrix(s.position_m, t.size, 3, f"{what} position_m"))


def _joint_truth(s: JointTruthStream) -> JointTruthStream:
    what = "groundtruth joint_states"
    t = _stamps(s.t_ns, what)
    names = _names(s.names, what)
    j = len(names)
    return s._replace(
        t_ns=t,
        names=names,
        position_rad=_matrix(s.position_rad, t.size, j, f"{what} position_rad"),
        velocity_radps=_matrix(s.velocity_radps, t.size, j, f"{what} velocity_radps"),
        effort_nm=_matrix(s.effort_nm, t.size, j, f"{what} effort_nm"),
    )


def _contacts(s: ContactStream) -> ContactStream:
    t = _stamps(s.t_ns, "groundtruth contacts")
    names = _names(s.link_names, "groundtruth contacts link_names")
    n = len(names)
    force = _matrix(s.normal_force_n, t.size, n, "groundtruth contacts normal_force_n")
    flags = np.asarray(s.in_contact)
    if flags.shape != (t.size, n) or flags.dtype != np.bool_:
        raise DatasetError(f"groundtruth contacts in_contact: {flags.dtype}{flags.shape}, expected bool ({t.size}, {n})")
    return s._replace(t_ns=t, link_names=names, normal_force_n=force, in_contact=flags)


def _camera(c: CameraCalibration) -> CameraCalibration:
    K = np.asarray(c.K, dtype=np.float64)
    if K.shape != (3, 3) or K[2, 2] != 1.0 or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise DatasetError(f"camera K: must be (3, 3) intrinsics with fx, fy > 0 and K[2,2] = 1, got {K.tolist()}")
    if int(c.width) <= 0 or int(c.height) <= 0 or not float(c.baseline_m) > 0:
        raise DatasetError(f"camera: width {c.width}, height {c.height}, baseline {c.baseline_m} m must be > 0")
    return c._replace(width=int(c.width), height=int(c.height), K=K, baseline_m=float(c.baseline_m))


def _tf_static(tfs: Iterable[StaticTransform]) -> tuple[StaticTransform, ...]:
    out = []
    for tf in tfs:
        q = np.asarray(tf.quat_xyzw, dtype=np.float64)
        p = np.asarray(tf.translation_m, dtype=np.float64)
        if q.shape != (4,) or p.shape != (3,) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise DatasetError(f"tf_static {tf.parent}->{tf.child}: needs translation (3,) and unit quat_xyzw (4,)")
        out.append(StaticTransform(str(tf.parent), str(tf.child), tuple(p.tolist()), tuple(q.tolist())))
    if not out:
        raise DatasetError("tf_static: at least the camera and IMU transforms are required")
    return tuple(out)
