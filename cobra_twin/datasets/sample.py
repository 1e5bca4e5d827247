"""The embedded sample: one rigid and one sand trial of 20 s that ``make demo`` reads.

Decision (measured 2026-12-12, ``cobra-twin generate --sample``): one 20 s trial with
424x240 stereo at 15 Hz, PNG images, 1 kHz ground truth, is 40.6 MB (rigid) / 40.8 MB
(sand) as MCAP; raw images would be ~50 MB (a 60 s raw trial is 150 MB). The procedural
textures are high-entropy on purpose (features must exist), so PNG saves little. Two
trials are far above "a few MB": the sample is NOT shipped in the package; it is
generated once, deterministically (fixed seeds), into a cache folder and reused (about
65 s of CPU for the pair; later calls return at once).
The folder name carries :data:`SAMPLE_VERSION` and a hash of the trial configurations,
so a change of the generator makes a new sample instead of reusing a stale one.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

from cobra_twin.datasets.bag_export import write_trial
from cobra_twin.datasets.hardware import HardwareConfig
from cobra_twin.datasets.trial import DEFAULT_START_NS, TrialConfig, generate_trial
from cobra_twin.errors import DatasetError

#: Bump when the sample's content changes for the same configurations.
SAMPLE_VERSION = 3
SAMPLE_DURATION_S = 20.0
_ROBOT_SEED = 2024


def sample_configs(duration_s: float = SAMPLE_DURATION_S) -> dict[str, TrialConfig]:
    """The two sample trials: gait1 at 0.3 Hz on rigid ground (with mocap) and on sand."""
    robot = HardwareConfig(seed=_ROBOT_SEED)
    return {
        terrain: TrialConfig(gait="gait1", terrain=terrain, freq_hz=0.3, duration_s=duration_s, seed=seed,
                             hardware=robot, start_ns=DEFAULT_START_NS + k * 600_000_000_000,
                             trial_id=f"sample_gait1_{terrain}_f030",
                             notes="cobra-twin embedded sample (generated once, cached)")
        for k, (terrain, seed) in enumerate((("rigid", 101), ("sand", 102)))
    }


def _key(configs: dict[str, TrialConfig]) -> str:
    digest = hashlib.sha256(repr(sorted((k, repr(v)) for k, v in configs.items())).encode()).hexdigest()
    return f"sample-v{SAMPLE_VERSION}-{digest[:12]}"


def default_cache_dir() -> Path:
    """``~/.cache/cobra-twin`` (the CLI may pass another folder, e.g. from XDG_CACHE_HOME)."""
    return Path.home() / ".cache" / "cobra-twin"


def sample_paths(cache_dir: str | os.PathLike[str] | None = None, *, duration_s: float = SAMPLE_DURATION_S,
                 on_trial: Callable[[str], None] | None = None) -> dict[str, Path]:
    """Paths of the sample MCAPs (``{"rigid": ..., "sand": ...}``), generating them if absent.

    Generation happens once per cache folder (about two minutes on one core); later calls
    return at once. Files are written via a temporary name, so an interrupted generation
    leaves no half sample behind.

    Raises
    ------
    DatasetError if the cache folder cannot be created or a trial cannot be written.
    """
    configs = sample_configs(duration_s)
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    folder = root / _key(configs)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"sample cache {folder} cannot be created: {err}; pass another cache folder") from err
    out: dict[str, Path] = {}
    for terrain, cfg in configs.items():
        path = folder / f"{cfg.name}.mcap"
        if not path.exists():
            if on_trial is not None:
                on_trial(cfg.name)
            write_trial(generate_trial(cfg).recording, path, "mcap", "png")
        out[terrain] = path
    return out
