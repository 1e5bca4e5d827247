"""What decides whether a trial's result is still good: its skip key.

A trial's result in the catalog is reused when the key matches: the SHA-256 of the input's
content (read in chunks, never whole in memory; every file of a bag or EuRoC folder), of the
analysis options (every field of :class:`~cobra_twin.pipeline.AnalysisConfig`, the topic map's
and a reference file's content) and of the platform version (``cobra_twin.__version__``).
File times and paths are left out: a copied or touched log with the same bytes is the same input.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

from cobra_twin import __version__
from cobra_twin.errors import IngestError
from cobra_twin.jsonio import to_jsonable
from cobra_twin.pipeline import AnalysisConfig

CHUNK_BYTES = 1 << 20
_NAMED_REFERENCES = ("auto", "mocap", "none")


def _update_with_file(h: "hashlib._Hash", path: Path) -> None:
    with path.open("rb") as f:
        while chunk := f.read(CHUNK_BYTES):
            h.update(chunk)


def input_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a trial's bytes: one file, or every file under a folder by relative path.

    Raises
    ------
    IngestError
        The file or a file in the folder cannot be read.
    """
    root = Path(path)
    h = hashlib.sha256()
    try:
        if root.is_dir():
            for f in sorted(p for p in root.rglob("*") if p.is_file()):
                h.update(f.relative_to(root).as_posix().encode() + b"\0")
                _update_with_file(h, f)
        else:
            _update_with_file(h, root)
    except OSError as err:
        raise IngestError(f"{root}: cannot be read to take its digest ({err.strerror or err}); "
                          f"check that the file exists and is readable") from err
    return h.hexdigest()


def _file_or_none(path: str | os.PathLike[str] | None) -> str | None:
    return None if path is None else input_digest(path)


def options_digest(cfg: AnalysisConfig, topic_map: str | os.PathLike[str] | None = None) -> str:
    """SHA-256 (hex) of everything besides the log that shapes a trial's result.

    Every field of ``cfg`` (nested calibration and segmentation values included), the topic
    map's content, and the reference file's content when ``cfg.reference`` names one.

    Raises
    ------
    IngestError
        The topic map or reference file cannot be read.
    """
    body = dataclasses.asdict(cfg)
    if cfg.reference not in _NAMED_REFERENCES:
        body["reference_sha256"] = _file_or_none(cfg.reference)
    body["topic_map_sha256"] = _file_or_none(topic_map)
    text = json.dumps(body, sort_keys=True, default=to_jsonable, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def skip_key(input_sha256: str, options_sha256: str, version: str = __version__) -> str:
    """The key a catalog row is reused under: input, options and platform version together."""
    return hashlib.sha256(f"{input_sha256}\n{options_sha256}\n{version}".encode()).hexdigest()
