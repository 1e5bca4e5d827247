"""ROS 2 bag folders: ``metadata.yaml`` plus one or more ``.db3`` or ``.mcap`` files.

Read without rosbags' Reader, which refuses a whole bag when one topic has a foreign
serialization format: sqlite3 files through the standard library, mcap files through
the tolerant :class:`~cobra_twin.ingest.readers.mcap.McapSource`. Split bags are read
file by file in the order metadata.yaml lists them; without metadata.yaml the folder's
storage files are read in split order (``_0``, ``_1``, ...). A ``.db3`` file given on
its own (no metadata.yaml lists it) is read alone, without its neighbours.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from cobra_twin.errors import IngestError
from cobra_twin.ingest.readers.base import Channel, Loss, RawBlock, RawMessage
from cobra_twin.ingest.readers.definitions import channel_decoder
from cobra_twin.ingest.readers.layout import split_order, storage_files
from cobra_twin.ingest.readers.mcap import McapFetcher, McapSource
from cobra_twin.ingest.typestores import DecoderUnavailable, store_for_distro

_FILE_SHIFT = 48


def _bag_files(folder: Path) -> tuple[list[Path], dict[str, Any], list[str]]:
    if folder.is_file():  # a lone storage file: its siblings are other logs
        return [folder], {}, [f"{folder.name}: storage file read alone (no metadata.yaml lists it)"]
    notes: list[str] = []
    meta_path = folder / "metadata.yaml"
    info: dict[str, Any] = {}
    if meta_path.exists():
        try:
            info = (yaml.safe_load(meta_path.read_text()) or {}).get("rosbag2_bagfile_information", {})
        except yaml.YAMLError as err:
            notes.append(f"metadata.yaml unparsable ({str(err).splitlines()[0]}); files read by name")
    names = info.get("relative_file_paths") or []
    files = [folder / n for n in names if (folder / n).exists()]
    for n in names:
        if not (folder / n).exists():
            notes.append(f"bag file {n} listed in metadata.yaml is missing")
    if not files:
        files = split_order(storage_files(folder))
        if files and not info:
            notes.append("no metadata.yaml: storage files read in split order (_0, _1, ...)")
    if not files:
        raise IngestError(f"{folder}: no ROS 2 bag files (.db3 or .mcap) in the folder")
    return files, info, notes


class Rosbag2Source:
    """A ROS 2 bag folder as a LogSource; channel ids carry the file index in bits 48+."""

    format = "ros2"

    def __init__(self, path: Path, topic_types: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self._files, self._info, self._notes = _bag_files(self.path)
        self._hints = dict(topic_types or {})
        self._distro = store_for_distro(str(self._info.get("ros_distro") or ""), False)
        self._losses: list[Loss] = []
        self._channels: dict[int, Channel] = {}
        self._declared = {
            t["topic_metadata"]["name"]: int(t.get("message_count", 0))
            for t in self._info.get("topics_with_message_count", []) or []
        }
        self._formats = {
            t["topic_metadata"]["name"]: str(t["topic_metadata"].get("serialization_format", "cdr"))
            for t in self._info.get("topics_with_message_count", []) or []
        }
        self._types = {
            t["topic_metadata"]["name"]: str(t["topic_metadata"].get("type", ""))
            for t in self._info.get("topics_with_message_count", []) or []
        }
        self._ranges = self._file_ranges()
        self._damaged: set[str] = {n for n in self._ranges if not (self.path / n).exists()}
        self._mcaps: dict[int, McapSource] = {}
        self._dbs: dict[int, sqlite3.Connection] = {}
        for k, f in enumerate(self._files):
            if f.suffix == ".mcap":
                self._open_mcap(k, f)
            else:
                self._open_db(k, f)

    def _file_ranges(self) -> dict[str, tuple[int, int]]:
        out = {}
        for item in self._info.get("files", []) or []:
            try:
                t0 = int(item["starting_time"]["nanoseconds_since_epoch"])
                out[str(item["path"])] = (t0, t0 + int(item["duration"]["nanoseconds"]))
            except (KeyError, TypeError, ValueError):
                continue
        return out

    def declared_topics(self) -> dict[str, tuple[int, str]]:
        """Topic -> (message count, type) as metadata.yaml lists them."""
        return {t: (n, self._types.get(t, "")) for t, n in self._declared.items()}

    def damaged_range(self) -> tuple[int | None, int | None]:
        """Time span (log time, ns) of the split files that are missing or lost messages."""
        for k, src in self._mcaps.items():
            if src.losses():
                self._damaged.add(self._files[k].name)
        spans = [self._ranges[n] for n in self._damaged if n in self._ranges]
        if not spans:
            return None, None
        return min(a for a, _ in spans), max(b for _, b in spans)

    def _open_mcap(self, k: int, f: Path) -> None:
        try:
            src = McapSource(f, self._hints)
        except IngestError as err:
            self._losses.append(Loss("*", -1, None, None, str(err)))
            self._damaged.add(f.name)
            return
        self._mcaps[k] = src
        for cid, ch in src.channels.items():
            self._channels[(k << _FILE_SHIFT) | cid] = ch._replace(
                id=(k << _FILE_SHIFT) | cid, declared_count=self._declared.get(ch.topic))

    def _open_db(self, k: int, f: Path) -> None:
        try:
            db = sqlite3.connect(f"file:{f}?mode=ro", uri=True)
            cols = {r[1] for r in db.execute("PRAGMA table_info(topics)")}
            rows = db.execute("SELECT id, name, type, serialization_format FROM topics").fetchall()
        except sqlite3.Error as err:
            self._losses.append(Loss("*", -1, None, None, f"{f.name}: not a readable sqlite3 bag ({err})"))
            self._damaged.add(f.name)
            return
        defs = self._db_defs(db)
        self._dbs[k] = db
        del cols
        for tid, name, typ, fmt in rows:
            cid = (k << _FILE_SHIFT) | int(tid)
            fmt = self._formats.get(name, fmt)  # metadata.yaml is what rosbag2 itself trusts
            # rosbag2 keys a service event's definition by the service ('pkg/srv/X')
            definition = defs.get(typ) or (defs.get(typ[: -len("_Event")])
                                           if "/srv/" in typ and typ.endswith("_Event") else None)
            self._channels[cid] = self._channel(cid, name, typ, fmt, definition)

    @staticmethod
    def _db_defs(db: sqlite3.Connection) -> dict[str, tuple[str, str]]:
        try:
            rows = db.execute(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
            ).fetchall()
        except sqlite3.Error:
            return {}
        # an empty text is kept: with encoding 'ros2msg' it is a type with no fields
        return {str(t): (str(e or ""), str(d or "")) for t, e, d in rows}

    def _channel(self, cid: int, topic: str, typ: str, fmt: str,
                 definition: tuple[str, str] | None) -> Channel:
        if fmt != "cdr":
            return Channel(cid, topic, typ, fmt, None,
                           f"serialization format {fmt!r} is not supported (cdr expected)",
                           self._declared.get(topic))
        enc, text = definition or ("", "")
        try:
            decode, notes = channel_decoder(typ, "cdr", enc, text, self._distro,
                                            defined=definition is not None)
            self._notes.extend(f"{topic}: {n}" for n in notes)
            return Channel(cid, topic, typ, "cdr", decode, None, self._declared.get(topic))
        except DecoderUnavailable as err:
            return Channel(cid, topic, typ, "cdr", None, str(err), self._declared.get(topic))

    @property
    def channels(self) -> Mapping[int, Channel]:
        for k, src in self._mcaps.items():  # channels found while reading
            for cid, ch in src.channels.items():
                key = (k << _FILE_SHIFT) | cid
                if key not in self._channels:
                    self._channels[key] = ch._replace(id=key)
        return self._channels

    def metadata(self) -> dict[str, str]:
        """``cobra_trial.*`` keys of metadata.yaml's custom_data (rosbag2 has no metadata records)."""
        custom = self._info.get("custom_data") or {}
        prefix = "cobra_trial."
        return {str(k)[len(prefix):]: str(v) for k, v in custom.items() if str(k).startswith(prefix)}

    def direct_tables(self) -> dict[str, tuple[str, pd.DataFrame]]:
        return {}

    def losses(self) -> list[Loss]:
        out = list(self._losses)
        for src in self._mcaps.values():
            out.extend(src.losses())
        return out

    def notes(self) -> list[str]:
        out = list(self._notes)
        for src in self._mcaps.values():
            out.extend(src.notes())
        return out

    def messages(self) -> Iterator[RawMessage]:
        for m in self._walk(blocks=False):
            assert isinstance(m, RawMessage)
            yield m

    def message_blocks(self) -> Iterator[RawMessage | RawBlock]:
        """:meth:`messages`, with the chunks of MCAP files their indexes describe as
        :class:`RawBlock` s (see :meth:`McapSource.message_blocks`)."""
        return self._walk(blocks=True)

    def _walk(self, blocks: bool) -> Iterator[RawMessage | RawBlock]:
        for k in range(len(self._files)):
            if k in self._mcaps:
                src = self._mcaps[k]
                high = k << _FILE_SHIFT
                for m in src.message_blocks() if blocks else src.messages():
                    if isinstance(m, RawBlock):
                        yield m._replace(channel_id=high | m.channel_id, pos=high | m.pos)
                    else:
                        yield RawMessage(high | m.channel_id, m.log_t_ns, m.data,
                                         (high | m.ref[0] if m.ref[0] >= 0 else -(high | 1), m.ref[1], m.ref[2]))
                self.channels  # noqa: B018 - register channels met inside chunks
            elif k in self._dbs:
                yield from self._db_messages(k, self._dbs[k])

    def _db_messages(self, k: int, db: sqlite3.Connection) -> Iterator[RawMessage]:
        try:
            cur = db.execute("SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp")
            for rid, tid, t, data in cur:
                yield RawMessage((k << _FILE_SHIFT) | int(tid), int(t), data, (k, int(rid), 0))
        except sqlite3.Error as err:
            self._losses.append(Loss("*", -1, None, None, f"{self._files[k].name}: {err}"))
            self._damaged.add(self._files[k].name)

    def close(self) -> None:
        for src in self._mcaps.values():
            src.close()
        for db in self._dbs.values():
            db.close()


class Rosbag2Fetcher:
    """Fetches one message of a ROS 2 bag by reference (sqlite row id or MCAP offset);
    files are opened per fetch."""

    def __init__(self, path: Path) -> None:
        self._files, _, _ = _bag_files(Path(path))
        self._mcap: dict[int, McapFetcher] = {}

    def fetch(self, topic: str, ref: tuple[int, int, int]) -> tuple[str, bytes]:
        a, b, c = ref
        if 0 <= a < len(self._files) and self._files[a].suffix == ".db3":
            try:
                db = sqlite3.connect(f"file:{self._files[a]}?mode=ro", uri=True)
                try:
                    row = db.execute("SELECT data FROM messages WHERE id = ?", (b,)).fetchone()
                finally:
                    db.close()
            except sqlite3.Error as err:
                raise IngestError(f"{topic}: {self._files[a].name} unreadable ({err})") from err
            if row is None:
                raise IngestError(f"{topic}: message row {b} no longer in {self._files[a].name}")
            return "raw", bytes(row[0])
        neg = a < 0
        a = -a if neg else a
        k, pos = a >> _FILE_SHIFT, a & ((1 << _FILE_SHIFT) - 1)
        f = self._mcap.setdefault(k, McapFetcher(self._files[k]))
        return f.fetch(topic, (-1 if neg else pos, b, c))

    def close(self) -> None:
        for f in self._mcap.values():
            f.close()
