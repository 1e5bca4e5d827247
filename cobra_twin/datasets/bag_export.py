"""Export a contract MCAP as a ROS 2 bag folder or a ROS 1 ``.bag`` (same messages).

Both exports stream the MCAP in log-time order (one message in memory at a time) and take
the message definitions from the schemas embedded in it, so a bag holds exactly what the MCAP
holds. The ``cobra_trial`` metadata goes to a sidecar ``trial.yaml``; for ROS 2 it (and the
``cobra_generation`` record, if any) also goes to ``custom_data`` in ``metadata.yaml`` as
``cobra_trial.<key>`` / ``cobra_generation.<key>``.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Literal

import yaml
from mcap.exceptions import McapError
from mcap.reader import McapReader, make_reader
from mcap.records import Channel, Message, Schema
from rosbags.interfaces import Connection, Nodetype, QosDurability
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from cobra_twin.datasets import rosmsg
from cobra_twin.datasets.mcap_writer import GENERATION_METADATA_NAME, TRIAL_METADATA_NAME, ImageFormat, write_mcap
from cobra_twin.datasets.recording import TrialRecording
from cobra_twin.errors import DatasetError

Ros2Storage = Literal["sqlite3", "mcap"]
Ros1Compression = Literal["none", "bz2", "lz4"]
LogFormat = Literal["mcap", "ros2", "ros2-mcap", "ros1"]
#: Formats :func:`write_trial` offers (``ros2`` = sqlite3 storage, ``ros2-mcap`` = mcap storage).
LOG_FORMATS: tuple[str, ...] = ("mcap", "ros2", "ros2-mcap", "ros1")

#: Name of the sidecar file holding the ``cobra_trial`` keys next to (ROS 1) or inside (ROS 2) a bag.
SIDECAR_NAME = "trial.yaml"

_STORAGE = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}


def sidecar_path(bag_path: str | os.PathLike[str]) -> Path:
    """Where the ``trial.yaml`` of a bag lives: inside a ROS 2 bag folder, beside a ROS 1 ``.bag``."""
    path = Path(bag_path)
    return path.parent / SIDECAR_NAME if path.suffix == ".bag" else path / SIDECAR_NAME


def export_ros2(
    mcap_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    storage: Ros2Storage = "sqlite3",
) -> Path:
    """Write the messages of a contract MCAP as a ROS 2 bag folder (rosbag2 format version 9).

    Parameters
    ----------
    mcap_path : source MCAP (as written by :func:`~cobra_twin.datasets.mcap_writer.write_mcap`).
    out_dir : bag folder to create; must not exist yet.
    storage : ``"sqlite3"`` (``.db3``) or ``"mcap"`` storage plugin.

    Returns
    -------
    Path of the bag folder (``metadata.yaml``, ``<name>.db3|.mcap``, ``trial.yaml``).

    Raises
    ------
    DatasetError
        If the MCAP cannot be read, ``out_dir`` exists, or ``storage`` is unknown.
    """
    if storage not in _STORAGE:
        raise DatasetError(f"storage {storage!r}: use 'sqlite3' or 'mcap'")
    out = Path(out_dir)
    if out.exists():
        raise DatasetError(f"ROS 2 bag folder {out} exists; remove it or choose another --out")
    with _open_mcap(mcap_path) as (reader, records):
        metadata = records[TRIAL_METADATA_NAME]
        try:
            writer = Writer2(out, version=Writer2.VERSION_LATEST, storage_plugin=_STORAGE[storage])
            with writer:
                for name in (TRIAL_METADATA_NAME, GENERATION_METADATA_NAME):
                    for key, value in records.get(name, {}).items():
                        writer.set_custom_data(f"{name}.{key}", value)
                connections: dict[int, Connection] = {}
                for schema, channel, message in _messages(reader, mcap_path):
                    if channel.id not in connections:
                        connections[channel.id] = writer.add_connection(
                            channel.topic,
                            schema.name,
                            msgdef=schema.data.decode("utf-8"),
                            rihs01=_ros2_store(schema).hash_rihs01(schema.name),
                            serialization_format=channel.message_encoding,
                            offered_qos_profiles=parse_qos(channel.metadata.get("offered_qos_profiles", "")),
                        )
                    writer.write(connections[channel.id], message.log_time, message.data)
        except DatasetError:
            shutil.rmtree(out, ignore_errors=True)
            raise
        except Exception as err:
            shutil.rmtree(out, ignore_errors=True)
            raise DatasetError(f"could not export {mcap_path} as a ROS 2 bag to {out}: {err}") from err
    _write_sidecar(sidecar_path(out), metadata)
    return out


def export_ros1(
    mcap_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    compression: Ros1Compression = "none",
) -> Path:
    """Write the messages of a contract MCAP as a ROS 1 bag (format 2.0).

    Types become their ROS 1 Noetic forms (``Header.seq`` = 0, ``CameraInfo.D/K/R/P``,
    ROS 1 md5 sums); ``cobra_msgs/msg/LinkContacts`` gets a ROS 1 definition; ``/tf_static``
    is marked ``latching=1``. The ``cobra_trial`` keys go to ``trial.yaml`` beside the bag.

    Raises
    ------
    DatasetError
        If the MCAP cannot be read, ``out_path`` exists, or a type has no ROS 1 wire form.
    """
    out = Path(out_path)
    if out.suffix != ".bag":
        raise DatasetError(f"ROS 1 bag path {out} must end in .bag")
    if out.exists():
        raise DatasetError(f"ROS 1 bag {out} exists; remove it or choose another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    dst = rosmsg.ros1_typestore()
    with _open_mcap(mcap_path) as (reader, records):
        metadata = records[TRIAL_METADATA_NAME]
        _check_sidecar(sidecar_path(out), metadata)
        try:
            writer = Writer1(out)
            if compression != "none":
                writer.set_compression(Writer1.CompressionFormat[compression.upper()])
            with writer:
                connections: dict[int, tuple[Connection, Callable[[bytes], memoryview]]] = {}
                for schema, channel, message in _messages(reader, mcap_path):
                    if channel.id not in connections:
                        connections[channel.id] = _ros1_connection(writer, dst, schema, channel)
                    conn, convert = connections[channel.id]
                    writer.write(conn, message.log_time, convert(message.data))
        except DatasetError:
            out.unlink(missing_ok=True)
            raise
        except Exception as err:
            out.unlink(missing_ok=True)
            raise DatasetError(f"could not export {mcap_path} as a ROS 1 bag to {out}: {err}") from err
    _write_sidecar(sidecar_path(out), metadata)
    return out


def write_trial(
    recording: TrialRecording,
    out: str | os.PathLike[str],
    log_format: LogFormat = "mcap",
    image_format: ImageFormat = "raw",
) -> Path:
    """Write one trial in any supported log format (the entry point for ``generate --format``).

    ``mcap`` writes ``out`` directly; the bag formats write a temporary MCAP beside ``out``
    (removed afterwards) and export it, so every format holds the same messages.

    Parameters
    ----------
    recording : the trial.
    out : ``*.mcap`` file, ROS 2 bag folder, or ``*.bag`` file, by ``log_format``.
    log_format : one of :data:`LOG_FORMATS`.
    image_format : ``"raw"`` Image or ``"png"`` CompressedImage.

    Returns
    -------
    Path of what was written.
    """
    if log_format not in LOG_FORMATS:
        raise DatasetError(f"log format {log_format!r}: use one of {list(LOG_FORMATS)}")
    target = Path(out)
    if log_format == "mcap":
        return write_mcap(recording, target, image_format)
    target.parent.mkdir(parents=True, exist_ok=True)
    temp = target.with_name(f".{target.name}.tmp.mcap")
    try:
        write_mcap(recording, temp, image_format)
        if log_format == "ros1":
            return export_ros1(temp, target)
        return export_ros2(temp, target, storage="mcap" if log_format == "ros2-mcap" else "sqlite3")
    finally:
        temp.unlink(missing_ok=True)


def _ros2_store(schema: Schema) -> Typestore:
    """Typestore built only from the MCAP schema, so the bag describes what the file holds."""
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema.data.decode("utf-8"), schema.name))
    return store


def _ros1_connection(
    writer: Writer1, dst: Typestore, schema: Schema, channel: Channel
) -> tuple[Connection, Callable[[bytes], memoryview]]:
    src = _ros2_store(schema)
    msgtype = schema.name
    if msgtype not in dst.fielddefs:
        types = get_types_from_msg(schema.data.decode("utf-8"), msgtype)
        types.pop("std_msgs/msg/Header", None)
        dst.register(types)
    if not _same_wire(src, dst, msgtype):
        raise DatasetError(
            f"topic {channel.topic}: {msgtype} in the MCAP differs on the wire from its ROS 1 Noetic form; "
            "no ROS 1 export for it"
        )
    qos = parse_qos(channel.metadata.get("offered_qos_profiles", ""))
    latching = int(any(q.durability == QosDurability.TRANSIENT_LOCAL for q in qos))
    msgdef, md5sum = rosmsg.ros1_definition(dst, msgtype)
    conn = writer.add_connection(channel.topic, msgtype, msgdef=msgdef, md5sum=md5sum, latching=latching)
    # cdr_to_ros1 of a ROS 2 store inserts the ROS 1 Header.seq (as 0) and re-aligns the payload.
    return conn, partial(src.cdr_to_ros1, typename=msgtype)


def _same_wire(src: Typestore, dst: Typestore, msgtype: str) -> bool:
    """Field types agree one by one (names may differ: d/D), Header aside (seq is added)."""
    if msgtype == "std_msgs/msg/Header":
        return True
    a, b = src.fielddefs[msgtype][1], dst.fielddefs[msgtype][1]
    if len(a) != len(b):
        return False
    for (_, da), (_, db) in zip(a, b, strict=True):
        if da != db:
            return False
        sub_a = da[1][0] if da[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE) else da
        if sub_a[0] == Nodetype.NAME and not _same_wire(src, dst, sub_a[1]):
            return False
    return True


@contextmanager
def _open_mcap(path: str | os.PathLike[str]) -> Iterator[tuple[McapReader, dict[str, dict[str, str]]]]:
    """Open an MCAP for streaming; yield its reader and its metadata records (``cobra_trial`` first)."""
    source = Path(path)
    try:
        stream = source.open("rb")
    except OSError as err:
        raise DatasetError(f"cannot open MCAP {source}: {err}") from err
    with stream:
        try:
            reader = make_reader(stream)
            records = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
        except (McapError, ValueError, OSError) as err:
            raise DatasetError(f"{source} is not a readable MCAP file: {err}") from err
        if TRIAL_METADATA_NAME not in records:
            raise DatasetError(f"{source} has no '{TRIAL_METADATA_NAME}' metadata record; is it a cobra-twin MCAP?")
        yield reader, records


def _messages(reader: McapReader, path: str | os.PathLike[str]) -> Iterator[tuple[Schema, Channel, Message]]:
    try:
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if schema is None or schema.encoding != rosmsg.SCHEMA_ENCODING:
                raise DatasetError(f"{path}: channel {channel.topic} has no ros2msg schema")
            yield schema, channel, message
    except McapError as err:
        raise DatasetError(f"{path}: MCAP read failed: {err}") from err


def _check_sidecar(path: Path, metadata: dict[str, str]) -> None:
    """Refuse to overwrite the sidecar of another trial (several ROS 1 bags in one folder)."""
    if path.exists():
        try:
            previous = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except (OSError, yaml.YAMLError):
            previous = {}
        if isinstance(previous, dict) and previous.get("trial_id") != metadata.get("trial_id"):
            raise DatasetError(
                f"{path} belongs to trial {previous.get('trial_id')!r}, not {metadata.get('trial_id')!r}; "
                "export each ROS 1 bag into its own folder"
            )


def _write_sidecar(path: Path, metadata: dict[str, str]) -> None:
    """Write the flat ``cobra_trial`` string map as YAML."""
    _check_sidecar(path, metadata)
    text = yaml.safe_dump(dict(sorted(metadata.items())), sort_keys=True, allow_unicode=True)
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as err:
        raise DatasetError(f"could not write {path}: {err}") from err
