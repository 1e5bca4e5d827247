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

The cache is checked, not trusted: generation writes the sha256 of each file to
``SHA256SUMS`` beside them (the ``sha256sum`` format, so ``sha256sum -c SHA256SUMS`` checks
it by hand too), and every use re-hashes the files (~0.1 s per 40 MB). A missing, damaged
or truncated file, or one without a recorded digest, is generated again with a one-line
note (stderr by default), rather than analysed damaged.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

from cobra_twin.datasets.bag_export import write_trial
from cobra_twin.datasets.campaign import with_frame_callback
from cobra_twin.datasets.hardware import HardwareConfig
from cobra_twin.datasets.trial import DEFAULT_START_NS, TrialConfig, generate_trial
from cobra_twin.errors import DatasetError

#: Bump when the sample's content changes for the same configurations.
#: v4: the logs gained /groundtruth/com and /groundtruth/joint_states.
SAMPLE_VERSION = 5
SAMPLE_DURATION_S = 20.0
#: The digest file of a sample folder (``sha256sum`` format: ``<hex>  <file name>``).
DIGEST_NAME = "SHA256SUMS"
_ROBOT_SEED = 2024
_CHUNK = 1 << 20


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


def _key(configs: Mapping[str, TrialConfig]) -> str:
    digest = hashlib.sha256(repr(sorted((k, repr(v)) for k, v in configs.items())).encode()).hexdigest()
    return f"sample-v{SAMPLE_VERSION}-{digest[:12]}"


def default_cache_dir() -> Path:
    """``~/.cache/cobra-twin`` (the CLI may pass another folder, e.g. from XDG_CACHE_HOME)."""
    return Path.home() / ".cache" / "cobra-twin"


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with path.open("rb") as stream:
        for chunk in iter(lambda: stream.read(_CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


def read_digests(folder: Path) -> dict[str, str]:
    """File name -> recorded sha256 of a sample folder; empty when there is no readable list."""
    try:
        text = (folder / DIGEST_NAME).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return {}
    out = {}
    for line in text.splitlines():
        digest, sep, name = line.partition("  ")
        if sep and len(digest) == 64 and name:
            out[name] = digest.lower()
    return out


def _write_digests(folder: Path, digests: Mapping[str, str]) -> None:
    path = folder / DIGEST_NAME
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("".join(f"{d}  {n}\n" for n, d in sorted(digests.items())), encoding="utf-8")
    tmp.replace(path)


def _problem(path: Path, recorded: str | None) -> str | None:
    """Why a cached file cannot be used, or None when it matches its recorded digest."""
    if not path.is_file():
        return None if recorded is None else "missing"
    if recorded is None:
        return "no recorded sha256"
    if file_sha256(path) != recorded:
        return "sha256 mismatch (damaged or truncated)"
    return None


def _stderr_note(text: str) -> None:
    print(text, file=sys.stderr)


def sample_paths(cache_dir: str | os.PathLike[str] | None = None, *, duration_s: float = SAMPLE_DURATION_S,
                 on_trial: Callable[[str], None] | None = None,
                 configs: Mapping[str, TrialConfig] | None = None,
                 on_note: Callable[[str], None] = _stderr_note,
                 on_frame: Callable[[int, int], None] | None = None) -> dict[str, Path]:
    """Paths of the sample MCAPs (``{"rigid": ..., "sand": ...}``), generating them if absent.

    Generation happens once per cache folder (about two minutes on one core); later calls
    verify each file against its recorded sha256 and return. Files are written via a
    temporary name and their digests recorded after, so an interrupted generation leaves no
    half sample that passes the check.

    Parameters
    ----------
    cache_dir : cache root (default :func:`default_cache_dir`); the sample goes to a
        versioned sub-folder.
    duration_s : length of each sample trial, s (ignored when ``configs`` is given).
    on_trial : called with a trial's name before it is generated.
    configs : the trials to use instead of :func:`sample_configs` (for tests: tiny samples).
    on_note : receives the one-line note on a damaged cached file (default: stderr).
    on_frame : ``on_frame(done, total)`` after each stereo pair of a trial being generated.

    Raises
    ------
    DatasetError if the cache folder cannot be created or a trial cannot be written.
    """
    chosen = dict(configs) if configs is not None else sample_configs(duration_s)
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    folder = root / _key(chosen)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"sample cache {folder} cannot be created: {err}; pass another cache folder") from err
    digests = read_digests(folder)
    out: dict[str, Path] = {}
    for terrain, cfg in chosen.items():
        path = folder / f"{cfg.name}.mcap"
        problem = _problem(path, digests.get(path.name))
        if problem is not None or not path.is_file():
            if problem is not None and path.exists():
                on_note(f"cached sample {path} unusable ({problem}); generating it again")
            path.unlink(missing_ok=True)
            if on_trial is not None:
                on_trial(cfg.name)
            write_trial(with_frame_callback(generate_trial(cfg).recording, on_frame), path, "mcap", "png")
            try:
                digests[path.name] = file_sha256(path)
                _write_digests(folder, digests)
            except OSError as err:
                raise DatasetError(f"could not record the sample's digests in {folder}: {err}") from err
        out[terrain] = path
    return out
