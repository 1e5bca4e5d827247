"""Campaigns of synthetic trials: the paper's sand-versus-rigid study and single trials.

The paper's field study ("Experiments") ran the sidewinding gaits gait1 (40 deg yaw /
20 deg pitch) and gait2 (60 / 30) at 0.2, 0.3 and 0.4 Hz on rigid ground and on sand,
eight sand trials per setting. :func:`paper_campaign` lays out that grid, ``repeats``
trials per cell with different seeds, all on ONE robot (one hardware seed), as in a lab.
:func:`generate_trials` writes every trial in the chosen log format and a
``campaign.yaml`` manifest that lists them.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

from cobra_twin.datasets.bag_export import LOG_FORMATS, LogFormat, write_trial
from cobra_twin.datasets.hardware import HardwareConfig
from cobra_twin.datasets.mcap_writer import ImageFormat
from cobra_twin.datasets.recording import StereoFrame, StereoSequence, TrialRecording
from cobra_twin.datasets.groundtruth import heading_change_per_cycle_deg
from cobra_twin.datasets.trial import (
    DEFAULT_START_NS,
    TrialConfig,
    TrialResult,
    draw_friction_asymmetry,
    generate_trial,
)
from cobra_twin.errors import ConfigError, DatasetError
from cobra_twin.sim.gaits import DEFAULT_RAMP_S

PAPER_GAITS: tuple[str, ...] = ("gait1", "gait2")
PAPER_TERRAINS: tuple[str, ...] = ("rigid", "sand")
PAPER_FREQS_HZ: tuple[float, ...] = (0.2, 0.3, 0.4)
CAMPAIGNS: tuple[str, ...] = ("paper",)
MANIFEST_NAME = "campaign.yaml"
#: Trials of a campaign start this far apart on the trial clock (a lab session).
TRIAL_SPACING_NS = 600 * 1_000_000_000

FrameCallback = Callable[[int, int], None]


ROBOT_KINDS = ("perturbed", "nominal")


@dataclass(frozen=True)
class CampaignOptions:
    """How a campaign's trials are made and written.

    Attributes
    ----------
    duration_s : length of each trial, s.
    repeats : trials per (gait, terrain, frequency) cell.
    seed : campaign seed: the robot's seed and the root of every trial seed.
    log_format : ``mcap``, ``ros2`` (sqlite3), ``ros2-mcap`` or ``ros1``.
    image_format : ``raw`` Image or ``png`` CompressedImage.
    resolution : ``424x240`` or ``848x480``.
    images : render stereo (False writes black frames; fast).
    overwrite : replace trials that already exist in the output folder.
    robot_kind : ``perturbed`` (the hardware stand-in, default) or ``nominal`` (no play, lag or
        spread: the twin's own model, for comparisons).
    backlash_deg : (min, max) servo play of the robot, deg, in place of the hardware
        default (2-10 deg, the paper's "up to 10 deg"); for sensitivity studies, e.g.
        (0, 0) for a robot without play. None keeps the default.
    friction_asymmetry : (min, max) magnitude of each trial's left/right friction asymmetry
        (``TrialConfig.friction_asymmetry``), drawn per trial uniformly with a random sign
        from the trial seed; None (default) for none. (0.4, 0.6) turns the robot by some
        3-15 deg per gait cycle more or less than it turns by itself (``datasets.trial``).
    still_s : still start of every trial, s (lying straight, zero goals, before the ramp).
    ramp_s : the gaits' start-up ramp, s.
    """

    duration_s: float = 60.0
    repeats: int = 1
    seed: int = 0
    log_format: str = "mcap"
    image_format: str = "raw"
    resolution: str = "424x240"
    images: bool = True
    overwrite: bool = False
    robot_kind: str = "perturbed"
    backlash_deg: tuple[float, float] | None = None
    friction_asymmetry: tuple[float, float] | None = None
    still_s: float = 0.0
    ramp_s: float = DEFAULT_RAMP_S

    def __post_init__(self) -> None:
        if self.repeats < 1:
            raise ConfigError(f"--repeats {self.repeats}: give at least 1 trial per cell")
        if self.log_format not in LOG_FORMATS:
            raise ConfigError(f"--format {self.log_format!r}: use one of {list(LOG_FORMATS)}")
        if self.image_format not in ("raw", "png"):
            raise ConfigError(f"--images {self.image_format!r}: use raw or png")
        if self.robot_kind not in ROBOT_KINDS:
            raise ConfigError(f"--robot {self.robot_kind!r}: use one of {list(ROBOT_KINDS)}")
        if self.backlash_deg is not None:
            self.robot()  # the hardware config checks the range and says how to fix it
        if self.friction_asymmetry is not None:
            self.asymmetry(0)  # checks the range and says how to fix it

    def asymmetry(self, trial_seed: int) -> float:
        """The signed friction asymmetry of the trial on ``trial_seed`` (0 without a range)."""
        if self.friction_asymmetry is None:
            return 0.0
        lo, hi = (float(v) for v in self.friction_asymmetry)
        return draw_friction_asymmetry(trial_seed, lo, hi)

    def trial(self, gait: str, terrain: str, freq_hz: float, seed: int, *, start_ns: int = DEFAULT_START_NS,
              trial_id: str = "", notes: str = "") -> TrialConfig:
        """One trial on the campaign robot with these options' duration, images, start and asymmetry."""
        return TrialConfig(gait=gait, terrain=terrain, freq_hz=freq_hz, seed=seed, start_ns=start_ns,
                           trial_id=trial_id, notes=notes, duration_s=self.duration_s, hardware=self.robot(),
                           images=self.images, resolution=self.resolution, still_s=self.still_s,
                           ramp_s=self.ramp_s, friction_asymmetry=self.asymmetry(seed))

    def robot(self) -> HardwareConfig:
        """The campaign robot on ``seed``: the stand-in or the nominal robot, with ``backlash_deg``."""
        robot = replace(HardwareConfig.nominal() if self.robot_kind == "nominal" else HardwareConfig(), seed=self.seed)
        if self.backlash_deg is None:
            return robot
        lo, hi = (float(v) for v in self.backlash_deg)
        return replace(robot, backlash_min_deg=lo, backlash_max_deg=hi)


def trial_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent trial seeds from a campaign seed (SeedSequence children)."""
    return [int(c.generate_state(1)[0]) for c in np.random.SeedSequence(seed).spawn(n)]


def paper_campaign(options: CampaignOptions) -> list[TrialConfig]:
    """The paper's grid {gait1, gait2} x {rigid, sand} x {0.2, 0.3, 0.4 Hz} x repeats."""
    cells = [(g, t, f) for g in PAPER_GAITS for t in PAPER_TERRAINS for f in PAPER_FREQS_HZ]
    n = len(cells) * options.repeats
    seeds = trial_seeds(options.seed, n)
    out = []
    for k, ((gait, terrain, freq), rep) in enumerate((c, r) for c in cells for r in range(options.repeats)):
        out.append(options.trial(
            gait=gait, terrain=terrain, freq_hz=freq, seed=seeds[k],
            start_ns=DEFAULT_START_NS + k * TRIAL_SPACING_NS,
            trial_id=f"{gait}_{terrain}_f{round(freq * 100):03d}_r{rep + 1:02d}",
            notes=f"synthetic, campaign 'paper' seed {options.seed}, repeat {rep + 1} of {options.repeats}"))
    return out


def single_trial(gait: str, terrain: str, freq_hz: float, options: CampaignOptions,
                 trial_id: str = "") -> TrialConfig:
    """One trial on the campaign robot (``options.seed``)."""
    return options.trial(gait=gait, terrain=terrain, freq_hz=freq_hz, seed=trial_seeds(options.seed, 1)[0],
                         trial_id=trial_id)


def trial_path(out_dir: Path, trial_id: str, log_format: str) -> Path:
    """Where a trial goes: ``<id>.mcap``, ``<id>/`` (ROS 2 folder) or ``<id>/<id>.bag``."""
    if log_format == "mcap":
        return out_dir / f"{trial_id}.mcap"
    if log_format == "ros1":
        return out_dir / trial_id / f"{trial_id}.bag"  # own folder: the sidecar trial.yaml
    return out_dir / trial_id


def with_frame_callback(recording: TrialRecording, callback: FrameCallback | None) -> TrialRecording:
    """The same recording whose stereo iteration reports ``callback(done, total)`` per pair."""
    stereo = recording.stereo
    if callback is None or stereo is None:
        return recording
    total = len(stereo)

    def frames() -> Iterator[StereoFrame]:
        for i, frame in enumerate(stereo):
            yield frame
            callback(i + 1, total)

    return replace(recording, stereo=StereoSequence(stereo.t_ns, frames))


def _remove(path: Path) -> None:
    import shutil

    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


def write_one(config: TrialConfig, out_dir: Path, options: CampaignOptions,
              on_frame: FrameCallback | None = None) -> dict[str, Any]:
    """Generate and write one trial; returns its manifest entry."""
    target = trial_path(out_dir, config.name, options.log_format)
    if target.exists():
        if not options.overwrite:
            raise DatasetError(f"{target} exists; pass --overwrite or choose another --out")
        _remove(target)
    t0 = time.perf_counter()
    result = generate_trial(config)
    # CampaignOptions.__post_init__ has checked both formats against the writers' lists
    path = write_trial(with_frame_callback(result.recording, on_frame), target,
                       cast(LogFormat, options.log_format), cast(ImageFormat, options.image_format))
    return manifest_entry(result, path, out_dir, options, time.perf_counter() - t0)


def _size_bytes(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return path.stat().st_size


def manifest_entry(result: TrialResult, path: Path, out_dir: Path, options: CampaignOptions,
                   seconds: float) -> dict[str, Any]:
    """What ``campaign.yaml`` says about one trial."""
    cfg, rec = result.config, result.recording
    head = result.run.head
    return {
        "trial_id": rec.metadata["trial_id"],
        "path": os.path.relpath(path, out_dir),
        "format": options.log_format,
        "image_format": options.image_format,
        "gait": cfg.gait,
        "terrain": cfg.terrain,
        "freq_hz": cfg.freq_hz,
        "duration_s": cfg.duration_s,
        "seed": cfg.seed,
        "robot_seed": cfg.hardware.seed,
        "still_s": cfg.still_s,
        "ramp_s": cfg.ramp_s,
        "friction_asymmetry": round(cfg.friction_asymmetry, 6),
        "turn_deg_per_cycle": _turn_deg_per_cycle(result),
        "mocap": rec.mocap is not None,
        "images": cfg.images,
        "resolution": cfg.resolution,
        "start_ns": cfg.start_ns,
        "frames": len(rec.stereo) if rec.stereo is not None else 0,
        "size_bytes": _size_bytes(path),
        "generation_s": round(seconds, 2),
        "head_displacement_m": round(float(np.hypot(head["x_m"].iloc[-1] - head["x_m"].iloc[0],
                                                     head["y_m"].iloc[-1] - head["y_m"].iloc[0])), 4),
    }


def _turn_deg_per_cycle(result: TrialResult) -> float | None:
    """Mean heading change per whole gait cycle after the still part, the ramp and one cycle
    (twin truth, for scoring), deg; None when no whole cycle is left."""
    cfg = result.config
    period = 1.0 / cfg.freq_hz
    try:
        turns = heading_change_per_cycle_deg(result.run, period, cfg.still_s + cfg.ramp_s + period)
    except DatasetError:
        return None
    return round(float(np.mean(turns)), 3)


def write_manifest(out_dir: Path, name: str, options: CampaignOptions, entries: Sequence[dict[str, Any]],
                   robot: HardwareConfig) -> Path:
    """Write ``campaign.yaml`` (the campaign, the robot, the trials)."""
    from cobra_twin.datasets.hardware import draw_hardware

    doc = {
        "campaign": name,
        "generator": "cobra-twin generate",
        "seed": options.seed,
        "repeats": options.repeats,
        "duration_s": options.duration_s,
        "format": options.log_format,
        "image_format": options.image_format,
        "resolution": options.resolution,
        "still_s": options.still_s,
        "ramp_s": options.ramp_s,
        "friction_asymmetry": None if options.friction_asymmetry is None else list(options.friction_asymmetry),
        "robot": {"hardware_config": asdict(robot),
                  "drawn": draw_hardware(robot).as_dict()},
        "trials": list(entries),
    }
    path = out_dir / MANIFEST_NAME
    tmp = path.with_suffix(".yaml.part")
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    tmp.replace(path)
    return path


def generate_trials(name: str, trials: Sequence[TrialConfig], out_dir: str | os.PathLike[str],
                    options: CampaignOptions, on_trial: Callable[[int, int, str], None] | None = None,
                    on_frame: FrameCallback | None = None) -> Path:
    """Generate and write ``trials`` into ``out_dir`` with a ``campaign.yaml``; returns its path.

    The manifest is rewritten after each trial, so an interrupted campaign lists what it
    finished. ``on_trial(k, n, trial_id)`` is called before trial k (0-based) of n;
    ``on_frame(done, total)`` after each stereo pair is written.
    """
    if not trials:
        raise ConfigError("no trials to generate")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries: list[dict[str, Any]] = []
    manifest = out / MANIFEST_NAME
    for k, cfg in enumerate(trials):
        if on_trial is not None:
            on_trial(k, len(trials), cfg.name)
        entries.append(write_one(cfg, out, options, on_frame))
        manifest = write_manifest(out, name, options, entries, trials[0].hardware)
    return manifest


def campaign_trials(name: str, options: CampaignOptions) -> list[TrialConfig]:
    """The trials of a named campaign (``paper``)."""
    if name not in CAMPAIGNS:
        raise ConfigError(f"campaign {name!r} unknown; choose one of {list(CAMPAIGNS)}")
    return paper_campaign(options)
