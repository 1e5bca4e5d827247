"""Stereo VO results kept across analyses of the same log, beside the Parquet ingest cache.

A re-run of a campaign (the twin recalibrated, a report changed) analyses the same logs with
the same tracker: their VO, the costliest part of the estimate, is then read back instead of
recomputed. One ``.npz`` per key under ``<cache_dir>/vo/`` (no pickles), keyed by the log's
content hash (memoised per file stat, as the ingest cache does), the platform version,
:data:`VO_CACHE_FORMAT`, the :class:`VoConfig`, the stereo rig, the time origin and the image
topics. An entry that fails to load is recomputed and rewritten, never trusted half-way.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cobra_twin import __version__
from cobra_twin.estimation.from_log import Rig, stereo_rig, vo_from_trial
from cobra_twin.estimation.vo import RelativePoseEstimate, VoConfig, VoGap, VoResult
from cobra_twin.ingest import cache

VO_CACHE_FORMAT = 1  # bump when the tracker's numbers change for the same configuration
_FRAME_COLUMNS = ("t_s", "n_features", "n_stereo", "n_tracked", "n_inliers", "ok")


def vo_key(trial: Any, cfg: VoConfig, t0_ns: int, rig: Rig | None, cache_dir: Path) -> str:
    """SHA-1 (hex) naming the VO result of ``trial`` with ``cfg``, its stereo rig and ``t0_ns``."""
    images = trial.images
    doc = {
        "format": VO_CACHE_FORMAT, "version": __version__,
        "log": cache.memo_content_hash(Path(trial.source), cache_dir),
        "config": dataclasses.asdict(cfg), "rig": dataclasses.asdict(stereo_rig(trial, rig)), "t0_ns": int(t0_ns),
        "topics": None if images is None else [images.left_topic, images.right_topic],
    }
    return hashlib.sha1(json.dumps(doc, sort_keys=True, default=str).encode(), usedforsecurity=False).hexdigest()


def vo_from_trial_cached(trial: Any, cfg: VoConfig, t0_ns: int, progress: Any = None, rig: Rig | None = None,
                         cache_dir: str | os.PathLike[str] | None = None) -> VoResult:
    """:func:`~cobra_twin.estimation.from_log.vo_from_trial`, read from ``cache_dir`` when an
    earlier analysis of the same log and tracker stored it (and stored there when not).

    Without ``cache_dir`` it is ``vo_from_trial`` itself. The result read back is the one
    computed: the same arrays, bit for bit.
    """
    if cache_dir is None:
        return vo_from_trial(trial, cfg, t0_ns, progress, rig)
    path = Path(cache_dir) / "vo" / f"{vo_key(trial, cfg, t0_ns, rig, Path(cache_dir))}.npz"
    got = load_vo(path)
    if got is not None:
        return got
    vo = vo_from_trial(trial, cfg, t0_ns, progress, rig)
    save_vo(path, vo)
    return vo


def save_vo(path: Path, vo: VoResult) -> None:
    """Write ``vo`` to ``path`` (``.npz``) through a temporary file; a failed write leaves nothing."""
    n = len(vo.steps)
    arrays: dict[str, Any] = {
        "step_t": np.array([[s.t_from_s, s.t_s] for s in vo.steps], np.float64).reshape(n, 2),
        "step_T": np.array([s.T_prev_cur for s in vo.steps], np.float64).reshape(n, 4, 4),
        "step_cov": np.array([s.cov for s in vo.steps], np.float64).reshape(n, 6, 6),
        "step_counts": np.array([[s.n_tracked, s.n_inliers] for s in vo.steps], np.int64).reshape(n, 2),
        "gap_t": np.array([[g.t_from_s, g.t_s] for g in vo.gaps], np.float64).reshape(len(vo.gaps), 2),
        "gap_reason": np.array([g.reason for g in vo.gaps], dtype=np.str_),
        "dropped_frames": np.array(vo.dropped_frames, np.int64),
        "t_s": np.asarray(vo.t_s, np.float64), "T_world_cam": np.asarray(vo.T_world_cam, np.float64),
    }
    for c in _FRAME_COLUMNS:
        arrays[f"frame_{c}"] = vo.frames[c].to_numpy()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)  # a read-only cache still works, only without this entry


def load_vo(path: Path) -> VoResult | None:
    """The :class:`VoResult` stored at ``path``, or None when it is missing or unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError):
        return None
    try:
        steps = [RelativePoseEstimate(float(t[0]), float(t[1]), T, C, int(c[0]), int(c[1]))
                 for t, T, C, c in zip(a["step_t"], a["step_T"], a["step_cov"], a["step_counts"], strict=True)]
        gaps = [VoGap(float(t[0]), float(t[1]), str(r)) for t, r in zip(a["gap_t"], a["gap_reason"], strict=True)]
        frames = pd.DataFrame({c: a[f"frame_{c}"] for c in _FRAME_COLUMNS}, columns=list(_FRAME_COLUMNS))
        return VoResult(steps, gaps, frames, int(a["dropped_frames"]), a["t_s"], a["T_world_cam"])
    except (KeyError, ValueError, IndexError):
        return None
