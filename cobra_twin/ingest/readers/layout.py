"""How logs lie on disk: which files are logs, and when several files make one ROS 2 bag.

Kept apart from the format registry so that the readers themselves can use it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml

#: Files that are a log each (a ``.db3``/``.mcap`` in a ROS 2 bag folder is part of the bag).
LOG_SUFFIXES: Mapping[str, str] = {".mcap": "mcap", ".bag": "ros1", ".db3": "ros2"}
STORAGE_SUFFIXES = (".db3", ".mcap")
_SPLIT_NAME = re.compile(r"^(?P<stem>.*)_(?P<index>\d+)$")


def storage_files(folder: Path) -> list[Path]:
    """The ``.db3`` and ``.mcap`` files directly in ``folder``, by name."""
    return sorted(p for p in folder.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file())


def split_index(path: Path) -> tuple[str, int] | None:
    """``(stem, k)`` of a file rosbag2 names as split file k of a bag (``<stem>_<k>.db3``)."""
    m = _SPLIT_NAME.match(path.stem)
    return (m.group("stem"), int(m.group("index"))) if m else None


def is_split_bag(files: Sequence[Path]) -> bool:
    """True when ``files`` (two or more) are named as rosbag2 names the files of one split bag.

    ``<stem>_0``, ``<stem>_1``, ... with one stem and one suffix: a split bag that lost its
    metadata.yaml. Files named otherwise are separate logs.
    """
    if len(files) < 2 or len({f.suffix for f in files}) != 1:
        return False
    parts = [split_index(f) for f in files]
    if any(p is None for p in parts):
        return False
    return (len({p[0] for p in parts if p is not None}) == 1
            and sorted(p[1] for p in parts if p is not None) == list(range(len(files))))


def bag_member(path: Path) -> bool:
    """True when storage file ``path`` belongs to the ROS 2 bag of its folder.

    It does when the folder has a metadata.yaml that lists it (or lists no files, or cannot
    be parsed: the folder is then trusted to be one bag); a file beside no metadata.yaml
    is a log of its own.
    """
    meta = path.parent / "metadata.yaml"
    if not meta.is_file():
        return False
    try:
        info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information", {})
        names = info.get("relative_file_paths") or []
    except (OSError, yaml.YAMLError, AttributeError):
        return True
    return not names or path.name in {Path(str(n)).name for n in names}




def split_order(files: Sequence[Path]) -> list[Path]:
    """``files`` in the order a split bag was written (``_2`` before ``_10``), else by name."""
    if is_split_bag(files):
        return sorted(files, key=lambda f: split_index(f) or ("", 0))
    return sorted(files)
