"""EuRoC ASL folders: ``mav0/{imu0,cam0,cam1,state_groundtruth_estimate0|gt0}/data.csv``.

Topics are named after the sensor folders (``/imu0``, ``/cam0``, ``/cam1``, ``/gt0``);
the reader suggests roles for them. EuRoC quaternions are stored w first; tables use
the ROS order (qx, qy, qz, qw). Calibration comes from the ``sensor.yaml`` files
(``T_BS``: sensor to body; the body frame is the IMU frame, taken as the head frame).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import yaml

from cobra_twin.errors import IngestError
from cobra_twin.ingest.calibration import Calibration
from cobra_twin.ingest.readers.base import Channel, Loss, RawMessage

GT_FOLDERS = ("state_groundtruth_estimate0", "gt0")


def is_euroc(path: Path) -> bool:
    """True for a folder holding ``mav0/`` (or being ``mav0``) with a sensor folder."""
    root = path / "mav0" if (path / "mav0").is_dir() else path
    return path.is_dir() and any((root / s / "data.csv").exists()
                                 for s in ("imu0", "cam0", *GT_FOLDERS))


def read_sensor_yaml(path: Path) -> dict[str, Any]:
    """A EuRoC/Kalibr ``sensor.yaml`` (OpenCV's ``%YAML:1.0`` first line tolerated)."""
    text = path.read_text()
    if text.startswith("%YAML"):
        text = text.split("\n", 1)[1] if "\n" in text else ""
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as err:
        raise IngestError(f"{path}: unparsable sensor.yaml ({str(err).splitlines()[0]})") from err
    if not isinstance(data, dict):
        raise IngestError(f"{path}: sensor.yaml is not a mapping")
    return data


def T_BS(data: Mapping[str, Any]) -> npt.NDArray[np.float64] | None:
    """The 4x4 sensor-to-body transform of a sensor.yaml, or None."""
    t = data.get("T_BS")
    vals = t.get("data") if isinstance(t, dict) else t
    if vals is None or len(vals) != 16:
        return None
    return np.asarray(vals, dtype=np.float64).reshape(4, 4)


def _table(path: Path) -> pd.DataFrame:
    """A EuRoC data.csv (first line: '#'-prefixed column names) by column position."""
    df = pd.read_csv(path, header=0, skipinitialspace=True, dtype={0: np.int64})
    df.columns = pd.RangeIndex(df.shape[1])
    return df


def _csv(path: Path) -> npt.NDArray[np.float64]:
    return _table(path).to_numpy(np.float64)


def _stamps(path: Path) -> npt.NDArray[np.int64]:
    return _table(path)[0].to_numpy(np.int64)


def _names(path: Path) -> list[str]:
    return [str(n).strip() for n in _table(path)[1].tolist()]


class EurocSource:
    """A EuRoC ASL folder as a LogSource (everything comes as direct tables)."""

    format = "euroc"
    suggested_roles = {"imu": "/imu0", "left_image": "/cam0", "right_image": "/cam1",
                       "groundtruth_head_pose": "/gt0"}

    def __init__(self, path: Path, topic_types: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self.root = self.path / "mav0" if (self.path / "mav0").is_dir() else self.path
        self._losses: list[Loss] = []
        self._notes: list[str] = []
        self._tables: dict[str, tuple[str, pd.DataFrame]] | None = None

    @property
    def channels(self) -> Mapping[int, Channel]:
        return {}

    def metadata(self) -> dict[str, str]:
        return {}

    def messages(self) -> Iterator[RawMessage]:
        return iter(())

    def losses(self) -> list[Loss]:
        self.direct_tables()  # the losses are found while the tables are read
        return list(self._losses)

    def notes(self) -> list[str]:
        return list(self._notes)

    def close(self) -> None:
        return None

    def direct_tables(self) -> dict[str, tuple[str, pd.DataFrame]]:
        """The folder's tables, read once (image tables list only frames whose file exists)."""
        if self._tables is None:
            self._tables = self._read_tables()
        return dict(self._tables)

    def _read_tables(self) -> dict[str, tuple[str, pd.DataFrame]]:
        out: dict[str, tuple[str, pd.DataFrame]] = {}
        for name, fn in (("imu0", self._imu), ("cam0", self._cam), ("cam1", self._cam)):
            f = self.root / name / "data.csv"
            if f.exists():
                self._guard(out, f"/{name}", lambda f=f, fn=fn: fn(f))
        for gt in GT_FOLDERS:
            f = self.root / gt / "data.csv"
            if f.exists():
                self._guard(out, "/gt0", lambda f=f: self._gt(f))
                break
        return out

    def _guard(self, out: dict[str, tuple[str, pd.DataFrame]], topic: str, fn: Any) -> None:
        try:
            out[topic] = fn()
        except (ValueError, OSError, IndexError, KeyError, pd.errors.ParserError) as err:
            self._losses.append(Loss(topic, -1, None, None, f"unreadable data.csv ({err})"))

    def _imu(self, f: Path) -> tuple[str, pd.DataFrame]:
        a = _csv(f)
        t = _stamps(f)
        df = pd.DataFrame({
            "t_ns": t, "log_t_ns": t,
            "ax_mps2": a[:, 4], "ay_mps2": a[:, 5], "az_mps2": a[:, 6],
            "wx_radps": a[:, 1], "wy_radps": a[:, 2], "wz_radps": a[:, 3],
        })
        return "sensor_msgs/msg/Imu", df

    def _cam(self, f: Path) -> tuple[str, pd.DataFrame]:
        t = _stamps(f)
        files = _names(f)
        present = np.array([(f.parent / "data" / n).is_file() for n in files], dtype=bool)
        if not present.all():
            lost = t[~present]
            first = files[int(np.flatnonzero(~present)[0])]
            self._losses.append(Loss(
                f"/{f.parent.name}", int(lost.size), int(lost.min()), int(lost.max()),
                f"{lost.size} image files listed in {f.parent.name}/data.csv are missing from "
                f"{f.parent.name}/data/ (first: {first})"))
        # ref0 stays the row of data.csv, which is what the fetcher looks the file up by
        df = pd.DataFrame({"t_ns": t, "log_t_ns": t, "ref0": np.arange(len(t), dtype=np.int64),
                           "ref1": np.zeros(len(t), np.int64), "ref2": np.zeros(len(t), np.int64),
                           "file": files})
        return "sensor_msgs/msg/Image", df[present].reset_index(drop=True)

    def _gt(self, f: Path) -> tuple[str, pd.DataFrame]:
        a = _csv(f)
        t = _stamps(f)
        cols = {"t_ns": t, "log_t_ns": t, "x_m": a[:, 1], "y_m": a[:, 2], "z_m": a[:, 3],
                "qx": a[:, 5], "qy": a[:, 6], "qz": a[:, 7], "qw": a[:, 4]}
        if a.shape[1] >= 17:
            cols.update(vx_mps=a[:, 8], vy_mps=a[:, 9], vz_mps=a[:, 10],
                        bwx_radps=a[:, 11], bwy_radps=a[:, 12], bwz_radps=a[:, 13],
                        bax_mps2=a[:, 14], bay_mps2=a[:, 15], baz_mps2=a[:, 16])
        return "geometry_msgs/msg/PoseStamped", pd.DataFrame(cols)

    def calibration(self) -> Calibration | None:
        """Stereo calibration from cam0/cam1 (and imu0) sensor.yaml, or None."""
        c0, c1 = self.root / "cam0" / "sensor.yaml", self.root / "cam1" / "sensor.yaml"
        if not c0.exists():
            return None
        d0 = read_sensor_yaml(c0)
        d1 = read_sensor_yaml(c1) if c1.exists() else d0
        return calibration_from_sensor_yaml(d0, d1, self._imu_T())

    def _imu_T(self) -> npt.NDArray[np.float64] | None:
        f = self.root / "imu0" / "sensor.yaml"
        return T_BS(read_sensor_yaml(f)) if f.exists() else np.eye(4)


def _K(d: Mapping[str, Any]) -> npt.NDArray[np.float64]:
    fu, fv, cu, cv = (float(v) for v in d["intrinsics"])
    return np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])


def calibration_from_sensor_yaml(
    left: Mapping[str, Any], right: Mapping[str, Any], T_body_imu: npt.NDArray[np.float64] | None
) -> Calibration:
    """Calibration from two EuRoC camera sensor.yaml mappings (baseline from the T_BS)."""
    try:
        T0, T1 = T_BS(left), T_BS(right)
        w, h = (int(v) for v in left["resolution"])
        K0, K1 = _K(left), _K(right)
    except (KeyError, TypeError, ValueError) as err:
        raise IngestError(f"EuRoC sensor.yaml lacks intrinsics/resolution/T_BS ({err})") from err
    baseline = 0.0
    if T0 is not None and T1 is not None:
        baseline = float(np.linalg.norm((np.linalg.inv(T0) @ T1)[:3, 3]))
    return Calibration(w, h, K0, K1, baseline, T0, T_body_imu, "cam0", "imu0")


class EurocFetcher:
    """Reads a EuRoC image file (PNG) by its row in ``camN/data.csv``."""

    def __init__(self, path: Path) -> None:
        self._root = path / "mav0" if (path / "mav0").is_dir() else path
        self._files: dict[str, list[str]] = {}

    def fetch(self, topic: str, ref: tuple[int, int, int]) -> tuple[str, bytes]:
        cam = topic.strip("/")
        if cam not in self._files:
            self._files[cam] = _names(self._root / cam / "data.csv")
        try:
            return "file", (self._root / cam / "data" / self._files[cam][ref[0]]).read_bytes()
        except (OSError, IndexError) as err:
            raise IngestError(f"{topic}: image {ref[0]} unreadable ({err})") from err

    def close(self) -> None:
        return None
