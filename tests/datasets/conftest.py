"""Fixtures for the datasets tests: small, realistic TrialRecordings built from closed forms.

No simulator: the head sways in yaw on flat ground while the joints follow a travelling
sine wave, so every stream has the contract rate, frame and units and known true values.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.datasets.recording import (
    BatteryStream,
    CameraCalibration,
    ContactStream,
    GroundTruth,
    ImuStream,
    JointCommandStream,
    JointStateStream,
    JointTruthStream,
    PointStream,
    PoseStream,
    StaticTransform,
    StereoFrame,
    StereoSequence,
    TrialRecording,
)
from cobra_twin.model.spec import joint_names, link_names

#: Rates of the fixture streams (contract: IMU 200, joints 100, stereo 15, mocap 120 Hz).
RATES_HZ = {"imu": 200.0, "joints": 100.0, "stereo": 15.0, "battery": 5.0, "mocap": 120.0, "sim": 240.0}
#: Trial clock origin: an epoch stamp, as a real log has (2026-01-01T00:00:00Z).
T0_NS = 1_767_225_600_000_000_000
#: Rotation head_link (x fwd, y left, z up) -> optical (x right, y down, z fwd), xyzw.
Q_HEAD_OPTICAL = (-0.5, 0.5, -0.5, 0.5)
WIDTH, HEIGHT, BASELINE_M = 64, 48, 0.050
FX = 40.0


def _stamps(rate_hz: float, duration_s: float) -> np.ndarray:
    n = int(np.floor(duration_s * rate_hz)) + 1
    return T0_NS + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)


def _yaw(t_s: np.ndarray) -> np.ndarray:
    """True head yaw, rad: 0.3 rad sway at 0.5 Hz."""
    return 0.3 * np.sin(2 * np.pi * 0.5 * t_s)


def _head_pose(t_ns: np.ndarray, rng: np.random.Generator | None, noise_m: float) -> PoseStream:
    t_s = (t_ns - T0_NS) * 1e-9
    psi = _yaw(t_s)
    pos = np.column_stack([0.05 * t_s, 0.02 * np.sin(2 * np.pi * 0.5 * t_s), np.full_like(t_s, 0.05)])
    if rng is not None:
        pos = pos + rng.normal(0.0, noise_m, pos.shape)
    quat = np.column_stack([np.zeros_like(psi), np.zeros_like(psi), np.sin(psi / 2), np.cos(psi / 2)])
    return PoseStream(t_ns, pos, quat)


def _imu(t_ns: np.ndarray, rng: np.random.Generator) -> ImuStream:
    t_s = (t_ns - T0_NS) * 1e-9
    w = 2 * np.pi * 0.5
    yaw_rate = 0.3 * w * np.cos(w * t_s)
    n = t_ns.size
    # Head nearly level: specific force is +g up = -y in the optical frame; yaw about head z
    # is about optical -y.
    accel = np.column_stack([np.zeros(n), np.full(n, -GRAVITY_MPS2), np.zeros(n)])
    gyro = np.column_stack([np.zeros(n), -yaw_rate, np.zeros(n)])
    accel = accel + rng.normal(0.0, 0.02, accel.shape)
    gyro = gyro + rng.normal(0.0, 0.002, gyro.shape)
    return ImuStream(t_ns, accel, gyro, accel_var_m2ps4=0.02**2, gyro_var_rad2ps2=0.002**2)


def _joint_wave(t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t_s = (t_ns - T0_NS)[:, None] * 1e-9
    w = 2 * np.pi * 0.3
    phase = np.arange(11)[None, :] * (2 * np.pi / 5.5)
    amp = np.where(np.arange(11) % 2 == 0, np.deg2rad(20.0), np.deg2rad(40.0))[None, :]
    return amp * np.sin(w * t_s + phase), amp * w * np.cos(w * t_s + phase)


def _quantize(q_rad: np.ndarray) -> np.ndarray:
    step = 2 * np.pi / 4096
    return np.round(q_rad / step) * step


def _contacts(t_ns: np.ndarray) -> ContactStream:
    t_s = (t_ns - T0_NS)[:, None] * 1e-9
    phase = np.arange(12)[None, :] * (2 * np.pi / 6)
    lift = np.sin(2 * np.pi * 0.3 * t_s + phase)
    in_contact = lift < 0.3
    force = np.where(in_contact, 7.11 * GRAVITY_MPS2 / 12 * (1.3 - lift), 0.0)
    return ContactStream(t_ns, in_contact, force)


def _com(t_ns: np.ndarray) -> PointStream:
    """True centre of mass: 0.2 m behind the head along world -x, 4 cm up, drifting with it."""
    head = _head_pose(t_ns, None, 0.0).position_m
    return PointStream(t_ns, head + np.array([-0.2, 0.0, -0.01]))


def _joint_truth(t_ns: np.ndarray) -> JointTruthStream:
    """True shaft angle / rate (the wave) and output torque, N m (within the 10 N m peak)."""
    q, dq = _joint_wave(t_ns)
    return JointTruthStream(t_ns, q, dq, 2.5 * np.sin(q) + 0.3 * dq)


def _texture(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (HEIGHT, WIDTH * 2), dtype=np.uint8)
    return base


def _stereo(t_ns: np.ndarray, seed: int) -> StereoSequence:
    texture = _texture(seed)
    disparity_px = 4  # fronto-parallel plane at depth FX * B / 4 = 0.5 m

    def frames() -> Iterator[StereoFrame]:
        for i, t in enumerate(t_ns.tolist()):
            shift = i % (WIDTH - disparity_px)
            left = texture[:, shift + disparity_px : shift + disparity_px + WIDTH]
            right = texture[:, shift : shift + WIDTH]
            yield StereoFrame(int(t), np.ascontiguousarray(left), np.ascontiguousarray(right))

    return StereoSequence(t_ns, frames)


def build_recording(duration_s: float = 2.0, *, mocap: bool = True, seed: int = 0) -> TrialRecording:
    """A small synthetic trial: `duration_s` of every contract stream, 64x48 images."""
    rng = np.random.default_rng(seed)
    t_imu = _stamps(RATES_HZ["imu"], duration_s)
    t_j = _stamps(RATES_HZ["joints"], duration_s)
    q, dq = _joint_wave(t_j)
    q_cmd, _ = _joint_wave(t_j + 20_000_000)  # commands lead the response by 20 ms
    t_bat = _stamps(RATES_HZ["battery"], duration_s)
    t_sim = _stamps(RATES_HZ["sim"], duration_s)
    K = np.array([[FX, 0.0, WIDTH / 2 - 0.5], [0.0, FX, HEIGHT / 2 - 0.5], [0.0, 0.0, 1.0]])
    return TrialRecording(
        metadata={
            "trial_id": f"fixture_{'rigid' if mocap else 'sand'}_{seed:03d}",
            "terrain": "rigid" if mocap else "sand",
            "gait": "gait1",
            "amp_yaw_deg": "40",
            "amp_pitch_deg": "20",
            "freq_hz": "0.3",
            "date": "2026-01-01",
            "notes": "synthetic test fixture",
        },
        imu=_imu(t_imu, rng),
        joint_states=JointStateStream(
            t_j, _quantize(q + rng.normal(0, 1e-3, q.shape)), dq, 0.4 * np.sin(q) + rng.normal(0, 5e-3, q.shape)
        ),
        joint_commands=JointCommandStream(t_j, q_cmd),
        battery=BatteryStream(t_bat, 16.2 - 0.05 * (t_bat - T0_NS) * 1e-9),
        camera=CameraCalibration(WIDTH, HEIGHT, K, BASELINE_M),
        tf_static=(
            StaticTransform("head_link", "camera_infra1_optical_frame", (0.06, 0.025, 0.02), Q_HEAD_OPTICAL),
            StaticTransform("head_link", "camera_imu_optical_frame", (0.06, 0.0, 0.02), Q_HEAD_OPTICAL),
            StaticTransform(
                "camera_infra1_optical_frame", "camera_infra2_optical_frame", (BASELINE_M, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
            ),
        ),
        stereo=_stereo(_stamps(RATES_HZ["stereo"], duration_s), seed),
        groundtruth=GroundTruth(_head_pose(t_sim, None, 0.0), _contacts(t_sim), _com(t_sim), _joint_truth(t_sim)),
        mocap=_head_pose(_stamps(RATES_HZ["mocap"], duration_s), rng, 0.001) if mocap else None,
        extra={"seed": str(seed), "generator": "tests/datasets/conftest.py"},
    )


@pytest.fixture(scope="session")
def make_recording() -> Callable[..., TrialRecording]:
    """Factory ``make_recording(duration_s=2.0, *, mocap=True, seed=0)`` for custom variants."""
    return build_recording


@pytest.fixture(scope="session")
def rigid_recording() -> TrialRecording:
    """2 s rigid-ground trial with mocap."""
    return build_recording(2.0, mocap=True, seed=0)


@pytest.fixture(scope="session")
def sand_recording() -> TrialRecording:
    """2 s sand trial, no mocap."""
    return build_recording(2.0, mocap=False, seed=1)


@pytest.fixture(scope="session")
def rigid_mcap(rigid_recording: TrialRecording, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rigid fixture written as a raw-image MCAP."""
    from cobra_twin.datasets.mcap_writer import write_mcap

    return write_mcap(rigid_recording, tmp_path_factory.mktemp("mcap") / "rigid.mcap")


@pytest.fixture(scope="session")
def sand_png_mcap(sand_recording: TrialRecording, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sand fixture written with PNG CompressedImage."""
    from cobra_twin.datasets.mcap_writer import write_mcap

    return write_mcap(sand_recording, tmp_path_factory.mktemp("mcap") / "sand_png.mcap", image_format="png")


# --- readers shared by the datasets tests ------------------------------------------------------


def read_mcap_ros2(path: Path) -> dict[str, list[tuple[int, int, object]]]:
    """Decode every message with ``mcap`` + ``mcap_ros2``: topic -> [(log_time, publish_time, msg)] in file order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[int, int, object]]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, message.publish_time, decoded))
    return out


def normalize(value: object) -> object:
    """Plain, comparable form of a rosbags message: lower-case field names (ROS 1 ``K`` = ROS 2
    ``k``), no ``Header.seq``, arrays as lists (uint8 as bytes), NaN as the string ``"nan"``."""
    fields = getattr(value, "__dataclass_fields__", None)
    if fields is not None:
        is_header = getattr(value, "__msgtype__", "") == "std_msgs/msg/Header"
        return {
            name.lower(): normalize(getattr(value, name))
            for name in fields
            if not (is_header and name == "seq")
        }
    if isinstance(value, np.ndarray):
        if value.dtype == np.uint8:
            return bytes(value)
        return [normalize(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [normalize(v) for v in value]
    if isinstance(value, float) and np.isnan(value):
        return "nan"
    return value


def read_any(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Decode with the rosbags AnyReader: topic -> [(log_time, normalized message)]."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path]) as reader:
        for connection, t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            out.setdefault(connection.topic, []).append((t_ns, normalize(msg)))
    return out


@pytest.fixture(scope="session")
def decode_mcap() -> Callable[[Path], dict[str, list[tuple[int, int, object]]]]:
    """:func:`read_mcap_ros2` as a fixture (mcap + mcap_ros2 DecoderFactory)."""
    return read_mcap_ros2


@pytest.fixture(scope="session")
def decode_any() -> Callable[[Path], dict[str, list[tuple[int, object]]]]:
    """:func:`read_any` as a fixture (rosbags AnyReader, normalized messages)."""
    return read_any
