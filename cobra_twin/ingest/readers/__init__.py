"""Format plug-ins: a small registry choosing a log source (and an image fetcher) by path."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

from cobra_twin.errors import IngestError
from cobra_twin.ingest.readers.base import Channel, ImageFetcher, LogSource, Loss, RawBlock, RawMessage
from cobra_twin.ingest.readers.euroc import EurocFetcher, EurocSource, is_euroc
from cobra_twin.ingest.readers.layout import (
    LOG_SUFFIXES,
    bag_member,
    is_split_bag,
    storage_files,
)
from cobra_twin.ingest.readers.mcap import McapFetcher, McapSource
from cobra_twin.ingest.readers.mcap_records import MAGIC
from cobra_twin.ingest.readers.rosbag1 import Rosbag1Fetcher, Rosbag1Source
from cobra_twin.ingest.readers.rosbag2 import Rosbag2Fetcher, Rosbag2Source

__all__ = ["FORMATS", "LOG_SUFFIXES", "Channel", "ImageFetcher", "LogSource", "Loss", "RawBlock", "RawMessage",
           "bag_member", "detect_format", "is_split_bag", "open_fetcher", "open_source",
           "storage_files"]


class Format(NamedTuple):
    """A registered log format: its source and its image fetcher."""

    source: Callable[..., Any]
    fetcher: Callable[[Path], ImageFetcher]


FORMATS: Mapping[str, Format] = {
    "mcap": Format(McapSource, McapFetcher),
    "ros2": Format(Rosbag2Source, Rosbag2Fetcher),
    "ros1": Format(Rosbag1Source, Rosbag1Fetcher),
    "euroc": Format(EurocSource, EurocFetcher),
}


def detect_format(path: Path) -> tuple[str, Path]:
    """``(format, path to open)`` of one log.

    A ``.db3``/``.mcap`` listed by its folder's metadata.yaml opens the bag folder; one
    beside no metadata.yaml is read alone; ``metadata.yaml`` itself opens its folder.

    Raises
    ------
    IngestError
        The path does not exist, is no log format ingest knows, or is a folder that holds
        several logs (several trials) rather than one.
    """
    if not path.exists():
        raise IngestError(f"{path}: no such file or folder")
    if path.is_dir():
        return _detect_folder(path)
    if path.name == "metadata.yaml":
        return _detect_folder(path.parent)
    with open(path, "rb") as f:
        head = f.read(13)
    if head.startswith(MAGIC[:5]):
        return ("ros2", path.parent) if bag_member(path) else ("mcap", path)
    if head.startswith(b"#ROSBAG V2.0"):
        return "ros1", path
    if path.suffix == ".db3" or head.startswith(b"SQLite format"):
        return ("ros2", path.parent) if bag_member(path) else ("ros2", path)
    if not head:
        raise IngestError(f"{path}: empty file")
    raise IngestError(f"{path}: unknown log format (not MCAP, ROS 1 bag v2.0, ROS 2 bag or EuRoC)")


def _detect_folder(path: Path) -> tuple[str, Path]:
    if is_euroc(path):
        return "euroc", path
    if (path / "metadata.yaml").exists():
        return "ros2", path
    try:
        files = storage_files(path)
        logs = sorted([*files, *(p for p in path.glob("*.bag") if p.is_file())])
    except OSError as err:
        raise IngestError(f"{path}: folder cannot be listed ({err.strerror})") from err
    if is_split_bag(files):
        return "ros2", path
    if len(logs) > 1:
        names = ", ".join(p.name for p in logs[:3]) + (", ..." if len(logs) > 3 else "")
        raise IngestError(
            f"{path}: folder holds {len(logs)} separate logs ({names}) and no metadata.yaml, "
            f"so it is {len(logs)} trials, not one ROS 2 bag: pass one file (e.g. {logs[0]}), "
            f"or run `cobra-twin analyze {path}` to analyse them all")
    if logs:
        raise IngestError(f"{path}: folder is no bag folder (no metadata.yaml); "
                          f"open the log in it directly: {logs[0]}")
    raise IngestError(
        f"{path}: folder holds no log (expected a ROS 2 bag with metadata.yaml and .db3/.mcap "
        "files, or a EuRoC folder with mav0/)"
    )


def open_source(path: Path, topic_types: Mapping[str, str] | None = None) -> LogSource:
    """Open ``path`` with the reader its format needs."""
    fmt, target = detect_format(path)
    src: LogSource = FORMATS[fmt].source(target, topic_types)
    return src


def open_fetcher(fmt: str, path: Path) -> ImageFetcher:
    """An image fetcher for a log of format ``fmt``."""
    return FORMATS[fmt].fetcher(path)
