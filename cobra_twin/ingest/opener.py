"""``open_trial``: any supported log -> :class:`~cobra_twin.ingest.trial.Trial`."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from cobra_twin.contract import NOMINAL_PACK_VOLTAGE_V
from cobra_twin.errors import IngestError, MissingRoleError
from cobra_twin.ingest import cache
from cobra_twin.ingest.calibration import calibration_from
from cobra_twin.ingest.discover import MANIFEST_NAME, trials_in
from cobra_twin.ingest.images import ImageIndex
from cobra_twin.ingest.ingest import Ingested, SkipNotExact, declared_total, ingest_source
from cobra_twin.ingest.progress import StageProgress, reporting_to
from cobra_twin.ingest.readers import detect_format, open_fetcher, open_source
from cobra_twin.ingest.topic_map import DEFAULT_TOPICS, ROLE_TYPES, ROLES, TopicMap
from cobra_twin.ingest.trial import TopicInfo, Trial
from cobra_twin.ingest.validate import build_report

# roles every COBRA trial should have; their absence is reported (not an error)
EXPECTED_ROLES = ("imu", "left_image", "right_image", "left_camera_info", "right_camera_info",
                  "joint_states", "joint_commands", "battery", "tf_static")


def open_trial(
    path: str | os.PathLike[str],
    topic_map: TopicMap | str | os.PathLike[str] | None = None,
    *,
    require: Iterable[str] = (),
    cache_dir: str | os.PathLike[str] | None = None,
    progress: StageProgress | None = None,
    skip: Iterable[str] = (),
    aside: Iterable[str] = (),
) -> Trial:
    """Read one trial log (MCAP, ROS 2 bag folder or lone .db3, ROS 1 bag, EuRoC folder).

    Parameters
    ----------
    path : log file or folder; a folder that is no log itself but holds exactly one trial
        (see :func:`~cobra_twin.ingest.discover.find_trials`) opens that trial.
    topic_map : roles -> topics (a TopicMap or a YAML path); contract defaults if None.
    require : roles that must have readable data.
    cache_dir : Parquet cache folder; a second open of the same content is read from it.
    progress : told of the stage "read", with the number of messages the log's index declares
        where it declares one, then advanced by the messages read (a read from the cache is
        one stage of no units).
    skip : roles whose tables the caller will not read: the trial is that of
        :meth:`Trial.without` ``(skip)`` (roles, topics and validation report those of the whole
        log), but the topics the topic map names for them are never made into tables (read
        from the log, their messages are decoded a block at a time for the report's statistics
        and dropped; from the cache, not loaded). A Parquet cache being filled gets every table.
    aside : roles whose tables the caller reads late, if at all: read from the log, the topics
        the topic map names for them are written to temporary files as they are decoded, never
        whole in memory, and the trial has them set aside (:meth:`Trial.set_aside`: a
        :meth:`Trial.table` of them reads them back); from the cache they are loaded as usual.

    Raises
    ------
    IngestError
        The path is no readable log at all, or a folder holding several trials (a folder
        of MCAP files, a campaign): pass one of them, or analyse the folder.
    MissingRoleError
        A required role has no readable topic.
    AmbiguousTopicError
        A role's default topic is absent and several topics carry its type.
    """
    path = one_trial(Path(path))
    progress = reporting_to(progress)
    tmap = topic_map if isinstance(topic_map, TopicMap) else (
        TopicMap.from_yaml(Path(topic_map)) if topic_map is not None else TopicMap.default())
    required = tuple(require)
    bad = [r for r in required if r not in ROLES]
    if bad:
        raise IngestError(f"unknown required role(s) {bad}; known roles: {', '.join(ROLES)}")
    hints = _type_hints(tmap)
    dropped = tuple(skip)
    skipped = skipped_topics(tmap, dropped)
    later = frozenset(tmap.topics[r] for r in aside if r in tmap.topics) - skipped
    trial = _open(path, hints, tmap, required, (skipped, later), cache_dir, progress)
    if any(t in skipped for r, t in trial.roles.items() if r not in dropped):  # a kept role reads one
        trial = _open(path, hints, tmap, required, (frozenset(), later), cache_dir, progress)
    return trial.without(dropped)


def skipped_topics(tmap: TopicMap, roles: tuple[str, ...]) -> frozenset[str]:
    """The topics ``tmap`` names for ``roles`` and for no other role."""
    kept = {t for r, t in tmap.topics.items() if r not in roles}
    return frozenset(t for r, t in tmap.topics.items() if r in roles and t not in kept)


def _open(path: Path, hints: dict[str, str], tmap: TopicMap, required: tuple[str, ...],
          topics: tuple[frozenset[str], frozenset[str]], cache_dir: str | os.PathLike[str] | None,
          progress: StageProgress) -> Trial:
    """The trial from the cache, else from the log (into the cache, whole); ``topics``: those
    skipped (no table) and those set aside as they are read, where the cache is not being filled."""
    skipped, later = topics
    _fmt, target = detect_format(path)
    ing = None
    key = None
    if cache_dir is not None:  # keyed by what is read: a bag folder, not the one file named
        key = cache.cache_key(target, hints, Path(cache_dir))
        ing = cache.load(Path(cache_dir), key, skipped)
        if ing is not None:
            progress.stage("read", None)
    if ing is None:
        ing = _read(path, hints, progress, *((skipped, later) if cache_dir is None else (frozenset(), frozenset())))
        if cache_dir is not None and key is not None:
            cache.save(Path(cache_dir), key, ing)
    return assemble(ing, tmap, required)


def one_trial(path: Path) -> Path:
    """``path`` if it is one log; else the one trial a folder holds.

    Raises
    ------
    IngestError
        ``path`` is no log and holds no trial, or holds several (named, with the fix).
    """
    if path.is_dir() and (path / MANIFEST_NAME).is_file():  # a campaign, whatever else is there
        refs = trials_in([path])
        if not refs:
            raise IngestError(f"{path / MANIFEST_NAME} lists no trials; open a log file or bag "
                              "folder instead")
    else:
        try:
            detect_format(path)
            return path
        except IngestError:
            if not path.is_dir():
                raise
            refs = trials_in([path])
            if not refs:
                raise
    if len(refs) == 1:
        return refs[0].path
    names = ", ".join(r.trial_id for r in refs[:3]) + (", ..." if len(refs) > 3 else "")
    raise IngestError(
        f"{path} holds {len(refs)} trials ({names}), not one: pass one of them to open it "
        f"(e.g. {refs[0].path}), or run `cobra-twin analyze {path}` to analyse them all")


def _type_hints(tmap: TopicMap) -> dict[str, str]:
    hints = {}
    for role, topic in {**DEFAULT_TOPICS, **dict(tmap.topics)}.items():
        types = sorted(ROLE_TYPES[role])
        if len(types) == 1:
            hints[topic] = types[0]
    hints.setdefault(DEFAULT_TOPICS["left_image"], "sensor_msgs/msg/Image")
    hints.setdefault(DEFAULT_TOPICS["right_image"], "sensor_msgs/msg/Image")
    return hints


def _read(path: Path, hints: dict[str, str], progress: StageProgress | None = None,
          skip: frozenset[str] = frozenset(), aside: frozenset[str] = frozenset()) -> Ingested:
    progress = reporting_to(progress)
    src = open_source(path, hints)
    try:
        progress.stage("read", declared_total(src))
        ing = ingest_source(src, progress.update, skip, aside)
    except SkipNotExact:  # a skipped topic's statistics need its whole table: read it all
        return _read(path, hints, progress)
    finally:
        src.close()
    if not ing.metadata:
        meta = _sidecar(Path(ing.source))
        if meta:
            ing = Ingested(**{**ing.__dict__, "metadata": meta})
    return ing


def _sidecar(source: Path) -> dict[str, str]:
    for cand in (source / "trial.yaml", source.parent / "trial.yaml",
                 source.with_suffix(".yaml")):
        if cand.is_file() and cand.name != "metadata.yaml":
            try:
                data = yaml.safe_load(cand.read_text())
            except (OSError, yaml.YAMLError):
                continue
            if isinstance(data, dict):
                data = data.get("cobra_trial", data)
                return {str(k): str(v) for k, v in data.items()}
    return {}


def assemble(ing: Ingested, tmap: TopicMap, required: tuple[str, ...] = ()) -> Trial:
    """Choose roles, build calibration, image index and report; check required roles."""
    readable = {t: ty for t, ty in ing.topic_types.items()
                if t in ing.stats and ing.stats[t].count > 0}
    roles, notes = tmap.resolve(readable, required)
    suggested = getattr(_source_class(ing.format), "suggested_roles", {})
    for role, topic in suggested.items():
        if role not in roles and role not in tmap.explicit and topic in readable:
            roles[role] = topic
    topics = {}
    for t, ty in ing.topic_types.items():
        s = ing.stats.get(t)
        topics[t] = TopicInfo(ty, s.count, s.t_first_ns, s.t_last_ns) if s else TopicInfo(
            ty, 0, None, None)
    calib = ing.calibration or calibration_from(
        ing.tables.get(roles.get("left_camera_info", "")),
        ing.tables.get(roles.get("right_camera_info", "")),
        ing.tables.get(roles.get("tf_static", "")),
    )
    wanted = list(dict.fromkeys([*EXPECTED_ROLES, *tmap.explicit, *required]))
    report = build_report(ing.stats, ing.losses, roles, wanted, [*ing.notes, *notes])
    for role in required:
        if role not in roles:
            raise MissingRoleError(_missing_message(role, tmap, ing))
    return Trial(ing.source, ing.format, dict(ing.metadata), topics, roles, calib, report,
                 _images(ing, roles), dict(ing.tables), _torque_function(), _aside=dict(ing.aside))


def _missing_message(role: str, tmap: TopicMap, ing: Ingested) -> str:
    topic = tmap.topics.get(role, "")
    lost = [l for l in ing.losses if l.topic == topic]
    if lost:
        return f"required role {role}: topic {topic} unreadable ({lost[0].reason}) in {ing.source}"
    if topic in ing.topic_types:
        return f"required role {role}: topic {topic} has no messages in {ing.source}"
    return (f"required role {role}: topic {topic} not in {ing.source}; map it with a topic map "
            f"('{role}: <topic>')")


def _source_class(fmt: str) -> Any:
    from cobra_twin.ingest.readers import FORMATS

    return FORMATS[fmt].source


def _images(ing: Ingested, roles: dict[str, str]) -> ImageIndex | None:
    left = roles.get("left_image")
    if left is None or left not in ing.images:
        return None
    right = roles.get("right_image")
    l_im = ing.images[left]
    r_spec = None
    if right is not None and right in ing.images:
        r_im = ing.images[right]
        r_spec = (right, r_im.msgtype, r_im.encoding, r_im.refs)
    source, fmt = Path(ing.source), ing.format
    return ImageIndex((left, l_im.msgtype, l_im.encoding, l_im.refs), r_spec,
                      functools.partial(open_fetcher, fmt, source))


class _TorqueFromCurrent:
    """``tau_XX_nm`` columns from ``i_XX_a`` through :class:`cobra_twin.model.servo.ServoModel`.

    A class rather than a closure so that a Trial pickles (Dask ships Trials to workers).
    """

    def __init__(self, model: Any) -> None:
        self._model = model

    def __call__(self, df: pd.DataFrame, v_bus: np.ndarray | None) -> pd.DataFrame:
        keys = sorted(c[2:4] for c in df.columns if c.startswith("i_") and c.endswith("_a"))
        if not keys:
            return df
        i_a = df[[f"i_{k}_a" for k in keys]].to_numpy(np.float64)
        dq = df[[f"dq_{k}_radps" for k in keys]].to_numpy(np.float64) if all(
            f"dq_{k}_radps" in df for k in keys) else np.zeros_like(i_a)
        v = np.full(len(df), NOMINAL_PACK_VOLTAGE_V) if v_bus is None else v_bus  # contract: 4S pack
        tau = np.asarray(self._model.torque_from_current(i_a, dq, v[:, None]), dtype=np.float64)
        out = df.copy()
        for j, k in enumerate(keys):
            out[f"tau_{k}_nm"] = tau[:, j]
        return out


def _torque_function() -> Callable[[pd.DataFrame, np.ndarray | None], pd.DataFrame] | None:
    """The torque column builder, or None while cobra_twin.model.servo is absent."""
    try:
        from cobra_twin.model import servo  # noqa: PLC0415 - optional until helper "twin" lands
    except ImportError:
        return None
    model_cls = getattr(servo, "ServoModel", None)
    params_cls = getattr(servo, "ServoParams", None)
    if model_cls is None or params_cls is None:
        return None
    return _TorqueFromCurrent(model_cls(params_cls()))
