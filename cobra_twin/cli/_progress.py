"""One progress bar over a verb's stages, with the current stage's own units in it.

The bar's total is the number of stages, known before the work starts; a stage that counts
units (messages read, stereo pairs) moves the bar smoothly through its share. Drawn on
stderr, and only when stderr is a terminal.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

_FORMAT = "{desc} {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]{postfix}"


class StageBar:
    """A :class:`cobra_twin.ingest.progress.StageProgress` drawn as one tqdm bar.

    Parameters
    ----------
    label : what the bar is about (the log's name).
    stages : the stage names, in the order they will start.
    disable : True to draw nothing; None (default): draw only when stderr is a terminal.
    """

    def __init__(self, label: str, stages: Sequence[str], disable: bool | None = None) -> None:
        from tqdm import tqdm

        self.stages = tuple(stages)
        self._bar: Any = tqdm(total=len(self.stages), desc=label, bar_format=_FORMAT, file=sys.stderr,
                              leave=False, dynamic_ncols=True, disable=disable)
        self.names: list[str] = []  # the stages started so far
        self._units: int | None = None
        self._done = 0
        self._moved = 0.0  # how far the current stage has moved the bar (< 1)

    def stage(self, name: str, units: int | None = None) -> None:
        self._finish_stage()
        self.names.append(name)
        self._units, self._done, self._moved = units, 0, 0.0
        self._bar.set_postfix_str(name, refresh=True)

    def update(self, n: int = 1) -> None:
        self._done += n
        if not self._units:
            return
        step = min(self._done / self._units, 1.0) - self._moved
        self._moved += step
        self._bar.set_postfix_str(f"{self.current} {self._done}/{self._units}", refresh=False)
        self._bar.update(step)

    @property
    def current(self) -> str:
        """The name of the stage under way ('' before the first)."""
        return self.names[-1] if self.names else ""

    @property
    def fraction(self) -> float:
        """The share of the work done, 0 .. 1 (also when nothing is drawn)."""
        done = max(len(self.names) - 1, 0) + (self._moved if self.names else 0.0)
        return done / max(len(self.stages), 1)

    def _finish_stage(self) -> None:
        if self.names and self._moved < 1.0:
            self._bar.update(1.0 - self._moved)
            self._moved = 1.0

    def close(self) -> None:
        self._finish_stage()
        self._bar.close()

    def __enter__(self) -> StageBar:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def sample_with_bar(cache_dir: Path | None) -> dict[str, Path]:
    """The embedded sample's paths (:func:`cobra_twin.datasets.sample.sample_paths`), with a
    line and a bar over the stereo pairs for each trial that has to be generated first."""
    from tqdm import tqdm

    from cobra_twin.datasets.sample import sample_paths

    bars: list[Any] = []

    def on_trial(name: str) -> None:
        for bar in bars:
            bar.close()
        print(f"generating the sample trial {name} (once; about a minute)", file=sys.stderr, flush=True)
        bars[:] = [tqdm(desc=f"generate {name}", unit="pair", file=sys.stderr, dynamic_ncols=True, leave=False)]

    def on_frame(done: int, total: int) -> None:
        bar = bars[-1]
        bar.total = total
        bar.n = done
        if done % 15 == 0 or done == total:
            bar.refresh()

    try:
        return sample_paths(cache_dir, on_trial=on_trial, on_frame=on_frame)
    finally:
        for bar in bars:
            bar.close()
