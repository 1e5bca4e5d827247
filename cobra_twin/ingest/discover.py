"""``find_trials``: the trial logs in whatever paths a user gives, one :class:`TrialRef` each.

What counts as one trial: a ``.mcap`` file, a ``.bag`` file, a ``.db3`` file no
metadata.yaml lists, a ROS 2 bag folder (metadata.yaml, or split files named
``<stem>_0``, ``<stem>_1``, ...), a EuRoC folder (``mav0/``). A ``campaign.yaml``
manifest (as ``cobra-twin generate`` writes it) is the trials it lists, and a folder that
holds one is that campaign. Any other folder is searched, recursively, for the above;
the search never descends into a trial's own folder, nor into hidden folders.

The manifest is parsed here rather than through ``cobra_twin.datasets``: ingest stays
independent of the package that writes synthetic trials.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import yaml

from cobra_twin.errors import IngestError
from cobra_twin.ingest.readers import LOG_SUFFIXES, detect_format, is_split_bag, storage_files
from cobra_twin.ingest.readers.euroc import is_euroc

MANIFEST_NAME = "campaign.yaml"
#: Appended to a trial id that another trial already has: ``id``, ``id~2``, ``id~3``, ...
DUPLICATE_MARK = "~"
LOOKED_FOR = ("MCAP files (.mcap), ROS 2 bags (folders with metadata.yaml, or .db3 files), "
              "ROS 1 bags (.bag), EuRoC folders (mav0/) and campaign manifests (campaign.yaml)")
_NO_METADATA: Mapping[str, Any] = MappingProxyType({})


class TrialRef(NamedTuple):
    """One trial found on disk.

    Attributes
    ----------
    path : what :func:`~cobra_twin.ingest.open_trial` takes for this trial: the log file,
        or the bag / EuRoC folder; absolute, symlinks resolved.
    format : ``mcap``, ``ros2``, ``ros1`` or ``euroc`` (a key of ``readers.FORMATS``); for a
        file whose content is no log, the format its suffix names (opening it then says why).
    trial_id : the manifest's ``trial_id``, else the file stem or folder name; unique within
        one :func:`find_trials` result (a repeated id gets ``~2``, ``~3``, ...).
    metadata : the manifest's entry for the trial (``gait``, ``terrain``, ``freq_hz``, ...),
        read-only; empty when no manifest lists it.
    manifest : the ``campaign.yaml`` that listed the trial, or None.
    """

    path: Path
    format: str
    trial_id: str
    metadata: Mapping[str, Any] = _NO_METADATA
    manifest: Path | None = None


def find_trials(paths: Sequence[str | os.PathLike[str]]) -> list[TrialRef]:
    """Every trial in ``paths`` (files, folders, campaign manifests), in the order given.

    A trial reached twice (the same resolved path) is listed once, with what its first
    mention says about it. Trials with the same id keep their own entry, the later ones
    renamed ``id~2``, ``id~3``, ... so that results written per id never overwrite each other.

    Raises
    ------
    IngestError
        A path does not exist or is no log; a manifest is unreadable or lists a trial that
        is missing; nothing at all was found.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]  # one path passed bare: not a sequence of characters
    if not paths:
        raise IngestError(f"no paths given: pass log files or folders holding {LOOKED_FOR}")
    found = trials_in(paths)
    if not found:
        named = ", ".join(str(p) for p in paths)
        raise IngestError(f"no trial logs found in {named}: looked for {LOOKED_FOR}")
    return found


def trials_in(paths: Sequence[str | os.PathLike[str]]) -> list[TrialRef]:
    """:func:`find_trials`, but an empty list where nothing is found.

    Raises
    ------
    IngestError
        As :func:`find_trials`, except for finding nothing.
    """
    found: list[TrialRef] = []
    visited: set[Path] = set()
    for p in paths:
        found.extend(_refs_at(Path(p), visited))
    return _unique_ids(_unique_paths(found))


def _refs_at(path: Path, visited: set[Path]) -> Iterator[TrialRef]:
    """The trials a path given by the user stands for."""
    if not path.exists():
        raise IngestError(f"{path}: no such file or folder")
    if path.is_file():
        if path.name == MANIFEST_NAME:
            yield from campaign_trials(path)
        else:
            yield _ref(path, strict=path.suffix not in LOG_SUFFIXES)
        return
    yield from _search(path, visited)


def _search(folder: Path, visited: set[Path]) -> Iterator[TrialRef]:
    key = folder.resolve()
    if key in visited:  # a symlink loop, or a folder given twice
        return
    visited.add(key)
    if (folder / MANIFEST_NAME).is_file():
        yield from campaign_trials(folder / MANIFEST_NAME)
        return
    try:
        entries = sorted(folder.iterdir())
        files = storage_files(folder)
    except OSError as err:
        raise IngestError(f"{folder}: folder cannot be listed ({err.strerror})") from err
    if (folder / "metadata.yaml").is_file() or is_euroc(folder) or is_split_bag(files):
        yield _ref(folder, strict=True)
        return
    for entry in entries:
        if entry.name.startswith("."):
            continue
        if entry.is_dir():
            yield from _search(entry, visited)
        elif entry.suffix in LOG_SUFFIXES and entry.is_file():
            yield _ref(entry, strict=False)


def _ref(path: Path, *, strict: bool, trial_id: str = "",
         metadata: Mapping[str, Any] = _NO_METADATA, manifest: Path | None = None) -> TrialRef:
    """The trial at ``path`` by the opener's own format detection.

    A file with a log suffix that detection refuses (empty, garbled) is still a trial
    unless ``strict``: opening it reports the damage, and a search must not hide it.
    """
    try:
        fmt, target = detect_format(path)
    except IngestError:
        if strict or not path.is_file() or path.suffix not in LOG_SUFFIXES:
            raise
        fmt, target = LOG_SUFFIXES[path.suffix], path
    target = target.resolve()
    return TrialRef(target, fmt, _clean_id(trial_id or _default_id(target)),
                    MappingProxyType(dict(metadata)), manifest)


def _default_id(target: Path) -> str:
    """File stem, or folder name (a EuRoC ``mav0`` folder goes by its parent's name)."""
    if target.is_file():
        return target.stem
    if target.name == "mav0" and target.parent.name:
        return target.parent.name
    return target.name


def _clean_id(trial_id: str) -> str:
    """An id that is one folder name (ids name result folders)."""
    out = trial_id.strip().replace("/", "_").replace("\\", "_")
    return out if out not in ("", ".", "..") else "trial"


# --------------------------------------------------------------------------- manifests


def campaign_trials(manifest: Path) -> list[TrialRef]:
    """The trials a ``campaign.yaml`` lists, paths taken relative to its folder.

    Schema (``cobra_twin.datasets.campaign.write_manifest``): a mapping with ``trials``, a
    list of entries each holding at least ``path`` (and ``trial_id``, ``gait``, ...).

    Raises
    ------
    IngestError
        The manifest is unreadable, is no campaign manifest, or lists a trial that is missing.
    """
    try:
        doc = yaml.safe_load(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise IngestError(f"{manifest}: campaign manifest unreadable ({err})") from err
    except yaml.YAMLError as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise IngestError(f"{manifest}: campaign manifest is no valid YAML ({first})") from err
    trials = doc.get("trials") if isinstance(doc, dict) else None
    if not isinstance(trials, list):
        raise IngestError(f"{manifest}: not a campaign manifest (a mapping with a 'trials' list "
                          "expected, as `cobra-twin generate` writes)")
    return [_manifest_ref(manifest, k, entry) for k, entry in enumerate(trials)]


def _manifest_ref(manifest: Path, k: int, entry: object) -> TrialRef:
    if not isinstance(entry, dict) or not isinstance(entry.get("path"), str) or not entry["path"]:
        raise IngestError(f"{manifest}: trial {k + 1} has no 'path' (each entry of 'trials' "
                          "needs the trial log's path relative to the manifest)")
    name = str(entry.get("trial_id") or entry["path"])
    path = manifest.parent / entry["path"]
    if not path.exists():
        raise IngestError(f"{manifest}: trial {name} is listed at {entry['path']}, but {path} "
                          "does not exist; restore it, or remove its entry from the manifest")
    return _ref(path, strict=path.suffix not in LOG_SUFFIXES,
                trial_id=str(entry.get("trial_id") or ""),
                metadata={str(key): v for key, v in entry.items()}, manifest=manifest.resolve())


# --------------------------------------------------------------------------- uniqueness


def _unique_paths(refs: Sequence[TrialRef]) -> list[TrialRef]:
    seen: set[Path] = set()
    out = []
    for r in refs:
        if r.path not in seen:
            seen.add(r.path)
            out.append(r)
    return out


def _unique_ids(refs: Sequence[TrialRef]) -> list[TrialRef]:
    """Ids made unique, case-insensitively (result folders on macOS and Windows)."""
    taken = {r.trial_id.casefold() for r in refs}
    used: set[str] = set()
    out = []
    for r in refs:
        trial_id = r.trial_id
        if trial_id.casefold() in used:
            n = 2
            while (f"{r.trial_id}{DUPLICATE_MARK}{n}".casefold() in used
                   or f"{r.trial_id}{DUPLICATE_MARK}{n}".casefold() in taken):
                n += 1
            trial_id = f"{r.trial_id}{DUPLICATE_MARK}{n}"
        used.add(trial_id.casefold())
        out.append(r._replace(trial_id=trial_id))
    return out
