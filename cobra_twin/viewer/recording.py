"""One trial as a rerun recording: hardware under ``/hw``, the twin under ``/sim``, one timeline.

Every time-varying signal is sent in bulk (``send_columns``) on the timeline ``log_clock``:
the log's own clock, int64 ns since the Unix epoch (a twin run is on it too: a replay is
stamped with the trial's clock). Per side (``/hw``, ``/sim``):

- ``robot/links``: the links as capsules (``body.capsule_poses``), one row per joint sample;
- ``head``: the head frame (``Transform3D`` + axes); ``head_path/<source>``: the whole head
  path (static; one strip per hardware head source, each other than the headline, e.g. the
  estimate beside mocap, aligned to the headline's first pose: it has no shared frame);
- ``contact_points``: a point under each link, green in contact, grey off, per contact sample
  (at most one per joint sample: a denser table is read at the rows nearest the joint stamps);
- ``q_deg/joint_NN``, ``tau_nm/joint_NN``: joint angle (deg) and torque (N m) per joint;
  ``contact/link_NN``: contact state (1 = touching) per link;
- ``/hw/tau_residual_nm/joint_NN``: measured torque minus the twin's at the same instant
  (where the twin covers it): what the twin does not explain;
- ``/hw/camera/left``: the left stereo image, re-encoded as JPEG at ``image_hz`` (default
  2 Hz), decoded from the log frame by frame, to keep the file small.

The default blueprint (``blueprint.trial_blueprint``) is stored in the file.

What the recording holds at once does not grow with the trial: a run's columns are read a
group at a time (``inputs.RunColumns``: joint angles with the head pose, then the torques),
the capsules posed and sent :data:`SEND_ROWS` rows at a time with each window's contact
points, the images encoded and sent :data:`SEND_IMAGES` at a time. Whole-trial columns of a
few signals (the stamps, one block of joint signals) are the most it holds, never a run whole.
"""

from __future__ import annotations

import os
import socket
import sys
import uuid
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple
from urllib.parse import urlsplit

import cv2
import numpy as np
import pandas as pd
import rerun as rr
from numpy.typing import NDArray

from cobra_twin.errors import CobraTwinError, ReportError
from cobra_twin.ingest import ImageIndex
from cobra_twin.locomotion.run import Run, interp_columns
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.viewer.blueprint import HW, IMAGE, SIM, VERDICT, signal_path, trial_blueprint
from cobra_twin.viewer.body import aligned_at_start, capsules_at, check_chain, nearest_rows, points_under
from cobra_twin.viewer.inputs import HEAD_POSE, RecordingInputs, RunColumns, duration_s, inputs_from_folder, \
    joint_columns

TIMELINE = "log_clock"
APPLICATION_ID = "cobra-twin"
RECORDING_NAME = "trial.rrd"
COLOURS = {HW: (70, 130, 220), SIM: (235, 140, 40)}
CONTACT_ON, CONTACT_OFF = (40, 200, 80), (150, 150, 150)
PATH_COLOURS = {"mocap": (230, 230, 230), "estimate": (200, 60, 160), "twin": COLOURS[SIM]}
#: Rows per ``send_columns`` call. rerun's allocator keeps what its largest chunks took: a whole
#: trial sent in one call left about 2 kB per capsule row resident after the file was written
#: (76 MB for 12 000 rows of 12 capsules, 103 MB for 24 000), in windows of this many rows 49 MB
#: whatever the length (its own fixed share). About 10 s of joint samples per window.
SEND_ROWS = 1000
#: Left images per ``send_columns`` call (10 s at the default 2 Hz, about 0.3 MB of JPEG): the
#: frames are encoded and sent a batch at a time, so a long trial's images are never all held.
SEND_IMAGES = 20


@dataclass(frozen=True)
class RecordingOptions:
    """How much of the log goes into the file.

    Attributes
    ----------
    image_hz : rate of the left stereo image in the recording, Hz (frames are picked from the
        log's, at most one per ``1 / image_hz`` s); 0 leaves the image out.
    jpeg_quality : JPEG quality of the re-encoded frames, 1..100.
    """

    image_hz: float = 2.0
    jpeg_quality: int = 75

    def __post_init__(self) -> None:
        if not (np.isfinite(self.image_hz) and self.image_hz >= 0):
            raise ReportError(f"image rate {self.image_hz} Hz must be 0 (no image) or positive")
        if not 1 <= self.jpeg_quality <= 100:
            raise ReportError(f"JPEG quality {self.jpeg_quality} must be in 1..100")


class RecordingSummary(NamedTuple):
    """What was recorded: per entity, the rows sent; the images; the file and its size (if saved)."""

    rows: Mapping[str, int]
    n_images: int
    duration_s: float
    notes: tuple[str, ...]
    path: Path | None = None
    n_bytes: int | None = None

    @property
    def bytes_per_log_s(self) -> float | None:
        return None if self.n_bytes is None or self.duration_s <= 0 else self.n_bytes / self.duration_s


def _time(t_ns: NDArray[np.int64]) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, timestamp=np.asarray(t_ns, np.int64).astype("datetime64[ns]"))


def _send(rec: rr.RecordingStream, path: str, t_ns: NDArray[np.int64],
          columns: Callable[[slice], Iterable[Any]]) -> None:
    """``send_columns`` of ``path`` in windows of :data:`SEND_ROWS` rows; ``columns(rows)`` gives
    the component columns of the rows ``rows`` (a slice of ``t_ns``)."""
    for start in range(0, len(t_ns), SEND_ROWS):
        rows = slice(start, start + SEND_ROWS)
        rec.send_columns(path, indexes=[_time(t_ns[rows])], columns=columns(rows))


def _series(rec: rr.RecordingStream, path: str, t_ns: NDArray[np.int64], values: NDArray[np.float64],
            label: str, rows: dict[str, int]) -> None:
    rec.log(path, rr.SeriesLines(names=label), static=True)
    _send(rec, path, t_ns, lambda r: rr.Scalars.columns(scalars=values[r]))
    rows[path] = len(t_ns)


class _ContactRows(NamedTuple):
    """A side's contact samples drawn under its links: stamps (M,), per-link state (M, L) and
    the joint-sample row (M,) nearest each (non-decreasing), whose link centres place them."""

    t_ns: NDArray[np.int64]
    state: NDArray[np.bool_]
    joint_row: NDArray[np.intp]


def _contact_rows(side: str, t_run: NDArray[np.int64], table: pd.DataFrame | None,
                  spec: CobraSpec) -> _ContactRows | None:
    """The contact samples inside the run (at most one per joint sample: a denser table is read
    at the rows nearest the joint stamps), or None when there are none."""
    if table is None:
        return None
    cols = [f"contact_{name.split('_')[-1]}" for name in spec.link_names]
    missing = [c for c in cols if c not in table.columns]
    if missing:
        raise ReportError(f"{side} contact table lacks {missing[:3]}; expected contact_NN for every link")
    t = table["t_ns"].to_numpy(np.int64)
    inside = (t >= t_run[0]) & (t <= t_run[-1])
    t, state = t[inside], table.loc[inside, cols].to_numpy(bool)
    if len(t) == 0:
        return None
    if len(t) > len(t_run):  # denser than the joints (the twin's 200 Hz truth): the rows nearest them
        keep = np.unique(nearest_rows(t, t_run))
        t, state = t[keep], state[keep]
    return _ContactRows(t, state, nearest_rows(t_run, t))


def _log_robot(rec: rr.RecordingStream, side: str, run: RunColumns, spec: CobraSpec, rows: dict[str, int],
               contacts: _ContactRows | None) -> None:
    """Links as capsules, the head frame, the joint angles, and the contact points under the links.

    The run's joint angles and head pose are read as one block (19 columns); the capsules are
    posed a window of :data:`SEND_ROWS` rows at a time as they are sent (the link frames of a
    whole run would take 128 B per link and sample at once), and each window's contact samples
    are placed under its link centres before the next window is posed.
    """
    check_chain(run.name, run.n_links, run.n_joints, spec)
    n, n_links, t_ns = len(run.t_ns), spec.n_modules, run.t_ns
    q = run.block(joint_columns("q", run.n_joints))
    head = run.block(HEAD_POSE)
    first = capsules_at(q[:1], head[:1, :3], head[:1, 3:], spec)
    path, points = f"{side}/robot/links", f"{side}/contact_points"
    rec.log(path, rr.Capsules3D(lengths=np.full(n_links, first.segment_m), radii=np.full(n_links, first.radius_m),
                                colors=[COLOURS[side]] * n_links, labels=list(spec.link_names), show_labels=False),
            static=True)
    rec.log(f"{side}/head", rr.TransformAxes3D(axis_length=0.1), static=True)
    if contacts is not None:
        rec.log(points, rr.Points3D.from_fields(radii=0.02), static=True)  # static parts: never positions (static wins)
        colours = np.where(contacts.state[..., None], np.array(CONTACT_ON, np.uint8), np.array(CONTACT_OFF, np.uint8))
    for start in range(0, n, SEND_ROWS):
        r = slice(start, start + SEND_ROWS)
        poses = capsules_at(q[r], head[r, :3], head[r, 3:], spec)
        cols = rr.Capsules3D.columns(translations=poses.start_m.reshape(-1, 3),
                                     quaternions=poses.quat_xyzw.reshape(-1, 4))
        rec.send_columns(path, indexes=[_time(t_ns[r])], columns=cols.partition(np.full(len(poses.start_m), n_links)))
        rec.send_columns(f"{side}/head", indexes=[_time(t_ns[r])],
                         columns=rr.Transform3D.columns(translation=head[r, :3], quaternion=head[r, 3:]))
        if contacts is not None:
            lo, hi = np.searchsorted(contacts.joint_row, [start, start + len(poses.start_m)])
            if hi > lo:
                under = points_under(poses.centre_m[contacts.joint_row[lo:hi] - start], spec.radius_m)
                rec.send_columns(points, indexes=[_time(contacts.t_ns[lo:hi])], columns=rr.Points3D.columns(
                    positions=under.reshape(-1, 3), colors=colours[lo:hi].reshape(-1, 3)).partition(
                    np.full(hi - lo, n_links)))
    rows[path] = rows[f"{side}/head"] = n
    if contacts is not None:
        rows[points] = len(contacts.t_ns)
    label = side.strip("/")
    for k, joint in enumerate(spec.joint_names):
        _series(rec, signal_path(side, "q_deg", joint), t_ns, np.degrees(q[:, k]), f"{label} {joint}", rows)


def _log_torques(rec: rr.RecordingStream, side: str, run: RunColumns, spec: CobraSpec, rows: dict[str, int]) -> None:
    """Joint torque per joint (N m), where the run has them (read as one block of J columns)."""
    names = joint_columns("tau", run.n_joints)
    if not run.has(names):
        return
    tau, label = run.block(names), side.strip("/")
    for k, joint in enumerate(spec.joint_names):
        _series(rec, signal_path(side, "tau_nm", joint), run.t_ns, tau[:, k], f"{label} {joint}", rows)


def _log_contact_series(rec: rr.RecordingStream, side: str, contacts: _ContactRows, spec: CobraSpec,
                        rows: dict[str, int]) -> None:
    """Contact state (1 = touching) per link, on the contact samples' stamps."""
    label = side.strip("/")
    for j, link in enumerate(spec.link_names):
        _series(rec, signal_path(side, "contact", link), contacts.t_ns, contacts.state[:, j].astype(np.float64),
                f"{label} {link}", rows)


def _log_side(rec: rr.RecordingStream, side: str, run: RunColumns, contacts: pd.DataFrame | None, spec: CobraSpec,
              rows: dict[str, int]) -> None:
    """One side's robot, joint signals and contacts (what ``_log_robot`` reads is freed on return)."""
    plan = _contact_rows(side, run.t_ns, contacts, spec)
    _log_robot(rec, side, run, spec, rows, plan)
    _log_torques(rec, side, run, spec, rows)
    if plan is not None:
        _log_contact_series(rec, side, plan, spec, rows)


def _log_paths(rec: rr.RecordingStream, side: str, runs: Mapping[str, RunColumns], headline: str) -> None:
    """Each source's head path; those other than the headline aligned to its start (no shared frame)."""
    ref = runs[headline].block(HEAD_POSE)
    for source, run in runs.items():
        pose = ref if source == headline else run.block(HEAD_POSE)
        path, label = pose[:, :3], f"head path ({source})"
        if source != headline:
            path = aligned_at_start(pose[:, :3], pose[:, 3:], ref[:, :3], ref[:, 3:])
            label = f"head path ({source}, aligned to {headline} at the start)"
        rec.log(f"{side}/head_path/{source}",
                rr.LineStrips3D([path], colors=[PATH_COLOURS.get(source, COLOURS[side])], radii=0.004,
                                labels=[label]), static=True)


def _log_residual(rec: rr.RecordingStream, hw: RunColumns, twin: RunColumns, spec: CobraSpec,
                  rows: dict[str, int]) -> bool:
    """Measured torque minus the twin's, at the hardware stamps the twin covers; False if none."""
    names = joint_columns("tau", hw.n_joints)
    if not (hw.has(names) and twin.has(names)):
        return False
    inside = (hw.t_ns >= twin.t_ns[0]) & (hw.t_ns <= twin.t_ns[-1])
    if inside.sum() < 2:
        return False
    t = hw.t_ns[inside]
    gap = hw.block(names)[inside]
    gap -= interp_columns(t.astype(np.float64), twin.t_ns.astype(np.float64), twin.block(names))
    for k, joint in enumerate(spec.joint_names):
        _series(rec, signal_path(HW, "tau_residual_nm", joint), t, gap[:, k], f"hw - twin {joint}", rows)
    return True


def image_frames(t_ns: NDArray[np.int64], rate_hz: float, t_from_ns: int, t_to_ns: int) -> NDArray[np.intp]:
    """Indices of the frames kept: inside [t_from, t_to], the first of each ``1 / rate_hz`` s slot."""
    inside = np.flatnonzero((t_ns >= t_from_ns) & (t_ns <= t_to_ns))
    if rate_hz <= 0 or inside.size == 0:
        return np.zeros(0, np.intp)
    slot = np.floor((t_ns[inside] - t_from_ns) * 1e-9 * rate_hz).astype(np.int64)
    first = np.concatenate([[True], np.diff(slot) > 0])
    kept: NDArray[np.intp] = inside[first]
    return kept


def _log_images(rec: rr.RecordingStream, images: ImageIndex, hw: RunColumns, opts: RecordingOptions,
                rows: dict[str, int], notes: list[str]) -> int:
    """The left images at ``opts.image_hz``; a frame the log no longer yields (a damaged log) is
    left out and counted in ``notes``, the others recorded."""
    idx = image_frames(images.t_ns, opts.image_hz, int(hw.t_ns[0]), int(hw.t_ns[-1]))
    blobs: list[bytes] = []
    kept: list[int] = []
    sent, lost, first_err = 0, 0, ""
    for i in idx:
        try:
            frame = images.left(int(i))
        except CobraTwinError as err:
            lost += 1
            first_err = first_err or str(err)
            continue
        ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, opts.jpeg_quality])
        if not ok:
            raise ReportError(f"left stereo frame {i} could not be encoded as JPEG")
        blobs.append(buf.tobytes())
        kept.append(int(i))
        if len(blobs) == SEND_IMAGES:
            sent += _send_images(rec, images.t_ns[np.asarray(kept)], blobs, first=sent == 0)
            blobs, kept = [], []
    if blobs:
        sent += _send_images(rec, images.t_ns[np.asarray(kept)], blobs, first=sent == 0)
    if lost:
        notes.append(f"{lost} of {idx.size} left images left out: the log no longer yields them ({first_err})")
    if sent:
        rows[IMAGE] = sent
    return sent


def _send_images(rec: rr.RecordingStream, t_ns: NDArray[np.int64], blobs: list[bytes], first: bool) -> int:
    """One batch of JPEG frames (the media type logged once, static, before the first)."""
    if first:
        rec.log(IMAGE, rr.EncodedImage.from_fields(media_type="image/jpeg"), static=True)
    rec.send_columns(IMAGE, indexes=[_time(t_ns)], columns=rr.EncodedImage.columns(blob=blobs))
    return len(blobs)


def _check_clock(hw: RunColumns, twin: RunColumns) -> None:
    if twin.t_ns[-1] < hw.t_ns[0] or twin.t_ns[0] > hw.t_ns[-1]:
        raise ReportError(f"twin run {twin.name} ({twin.t_ns[0]}..{twin.t_ns[-1]} ns) does not overlap the log "
                          f"({hw.t_ns[0]}..{hw.t_ns[-1]} ns); put the twin on the log's clock (a replay is)")


def log_trial(rec: rr.RecordingStream, inputs: RecordingInputs, options: RecordingOptions | None = None,
              spec: CobraSpec = COBRA) -> RecordingSummary:
    """Log one trial into ``rec`` (see the module docstring) and send its default blueprint."""
    opts = options or RecordingOptions()
    hw, twin = inputs.hw, inputs.twin
    rows: dict[str, int] = {}
    for side in (HW, SIM):
        rec.log(side, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if twin is not None:
        _check_clock(hw, twin)
    _log_side(rec, HW, hw, inputs.hw_contacts, spec, rows)
    _log_paths(rec, HW, inputs.hw_runs, inputs.headline)
    has_residual = False
    if twin is not None:
        _log_side(rec, SIM, twin, inputs.twin_contacts, spec, rows)
        _log_paths(rec, SIM, {"twin": twin}, "twin")
        has_residual = _log_residual(rec, hw, twin, spec, rows)
    # the analysis's verdict travels with the figures: a degraded trial says so in the viewer too
    rec.log(VERDICT, rr.TextDocument(inputs.verdict or "verdict unknown"), static=True)
    notes = list(inputs.notes)
    n_images = _log_images(rec, inputs.images, hw, opts, rows, notes) if inputs.images is not None else 0
    rec.send_blueprint(trial_blueprint(has_twin=twin is not None, has_image=n_images > 0, has_residual=has_residual))
    return RecordingSummary(rows=rows, n_images=n_images, duration_s=duration_s(hw), notes=tuple(notes))


def open_stream(trial_id: str) -> rr.RecordingStream:
    """A fresh recording stream for one trial (its own recording id, named after the trial)."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    rec.send_recording_name(trial_id)
    return rec


def save_recording(inputs: RecordingInputs, out: str | os.PathLike[str], options: RecordingOptions | None = None,
                   spec: CobraSpec = COBRA) -> RecordingSummary:
    """Write ``inputs`` as one ``.rrd`` file at ``out`` (written beside it, then moved into place)."""
    path = Path(out)
    part = path.with_name(f".{path.name}.part")
    rec = open_stream(inputs.trial_id)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        rec.save(part)
        summary = log_trial(rec, inputs, options, spec)
        rec.flush()
        rec.disconnect()
        os.replace(part, path)
    except OSError as err:
        raise ReportError(f"cannot write the recording {path}: {err}") from err
    finally:
        part.unlink(missing_ok=True)
    return summary._replace(path=path, n_bytes=path.stat().st_size)


def check_can_spawn() -> None:
    """Refuse ``--spawn`` where no viewer window can open (Linux without a display).

    Raises
    ------
    ReportError
        Neither DISPLAY nor WAYLAND_DISPLAY is set on Linux.
    """
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ReportError("--spawn cannot open a viewer here: no display (DISPLAY and WAYLAND_DISPLAY are unset); "
                          "write a file with --save FILE.rrd and open it with 'rerun FILE.rrd' where there is a "
                          "display, or stream to a running viewer with --connect HOST:PORT")


def grpc_url(addr: str) -> str:
    """A viewer's gRPC proxy URL from ``HOST:PORT`` (or a full ``rerun+http://.../proxy`` URL)."""
    if "://" in addr:
        return addr
    return f"rerun+http://{addr}/proxy"


def check_reachable(url: str, timeout_s: float = 3.0) -> None:
    """Refuse a viewer URL nothing listens at (rerun would retry it, then drop the data).

    Raises
    ------
    ReportError
        The URL has no host and port, or a TCP connection to them fails within ``timeout_s``.
    """
    parts = urlsplit(url)
    try:
        host, port = parts.hostname, parts.port
    except ValueError as err:
        raise ReportError(f"--connect {url}: {err}; give HOST:PORT, e.g. 127.0.0.1:9876") from None
    if host is None or port is None:
        raise ReportError(f"--connect {url}: no host and port; give HOST:PORT, e.g. 127.0.0.1:9876")
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as err:
        raise ReportError(f"--connect {url}: no viewer listens at {host}:{port} ({err}); start one there with "
                          f"'rerun' (default port 9876) or write a file with --save FILE.rrd") from None


def stream_recording(inputs: RecordingInputs, *, spawn: bool = False, connect: str | None = None,
                     options: RecordingOptions | None = None, spec: CobraSpec = COBRA) -> RecordingSummary:
    """Send ``inputs`` to a live viewer: a new one (``spawn``) or one listening at ``connect``.

    Raises
    ------
    ReportError
        ``spawn`` where no viewer window can open (no display), or neither target given.
    """
    if not spawn and connect is None:
        raise ReportError("give a viewer to send to: spawn or connect")
    rec = open_stream(inputs.trial_id)
    if spawn:
        check_can_spawn()
        rec.spawn()
    else:
        url = grpc_url(connect or "")
        check_reachable(url)
        rec.connect_grpc(url)
    summary = log_trial(rec, inputs, options, spec)
    try:
        rec.flush(timeout_sec=60.0)
    except RuntimeError as err:  # the viewer went away while the trial was being sent
        raise ReportError(f"the viewer stopped taking the recording: {err}") from None
    return summary


def write_recording(folder: str | os.PathLike[str], log: str | os.PathLike[str] | None = None, *,
                    out: str | os.PathLike[str] | None = None, twin: Run | None = None,
                    twin_contacts: pd.DataFrame | None = None, options: RecordingOptions | None = None,
                    topic_map: str | os.PathLike[str] | None = None,
                    image_index: ImageIndex | None = None) -> RecordingSummary:
    """``trial.rrd`` in a saved result folder, from the folder (and the log, for the images).

    Parameters
    ----------
    folder : a result folder written by ``analyze`` (``metrics.json``, ``run_*.parquet``,
        ``contact_timeline.parquet``; ``run_twin.parquet`` once replayed).
    log : the trial's log for the stereo images; ``metrics.json``'s ``source`` when None.
    out : where to write; ``folder / 'trial.rrd'`` when None.
    twin, twin_contacts : a twin run (and its contact table) to draw instead of the folder's.
    options : image rate and quality.
    topic_map : the log's topic map (YAML), as the analysis was given it.
    image_index : the log's images already open (the analysis's), instead of reading the log again.

    Returns
    -------
    What was written: ``path``, ``n_bytes``, ``bytes_per_log_s``, rows per entity, notes.
    """
    inputs = inputs_from_folder(folder, log, twin=twin, twin_contacts=twin_contacts, topic_map=topic_map,
                                image_index=image_index)
    target = Path(out) if out is not None else Path(folder) / RECORDING_NAME
    return save_recording(inputs, target, options)


def describe(summary: RecordingSummary) -> str:
    """One line: where, how big, per log second, and the image rate."""
    size: Any = summary.n_bytes
    per_s = summary.bytes_per_log_s
    where = f"{summary.path}: " if summary.path is not None else ""
    size_txt = f"{size / 1e6:.2f} MB, {per_s / 1e3:.0f} kB per log second, " if size is not None and per_s else ""
    return (f"{where}{size_txt}{summary.duration_s:.1f} s of log, {len(summary.rows)} entities, "
            f"{summary.n_images} left images")
