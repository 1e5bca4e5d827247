"""Progress across a campaign on stderr: done, skipped, failed, remaining and the ETA.

A tqdm bar on a terminal; otherwise (a log file, a CI job) one line per finished trial.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any

from cobra_twin.campaign.task import FAILED, SKIPPED, TrialOutcome


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class CampaignProgress:
    """Counts finished trials and says so (``update`` once per outcome; ``close`` at the end).

    The ETA is the wall time so far per finished trial times the trials remaining.
    """

    def __init__(self, total: int, stream: IO[str] | None = None) -> None:
        self.total = total
        self.done = self.skipped = self.failed = 0
        self._stream = stream if stream is not None else sys.stderr
        self._t0 = time.perf_counter()
        self._bar: Any = None
        if self._stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc="campaign", unit="trial", file=self._stream, dynamic_ncols=True)

    def say(self, text: str) -> None:
        """One line on the progress stream (above the bar when there is one)."""
        if self._bar is not None:
            self._bar.write(text, file=self._stream)
        else:
            print(text, file=self._stream, flush=True)

    @property
    def remaining(self) -> int:
        return self.total - self.done

    def eta_s(self) -> float | None:
        if self.done == 0:
            return None
        return (time.perf_counter() - self._t0) / self.done * self.remaining

    def status(self) -> str:
        eta = self.eta_s()
        return (f"done {self.done}/{self.total} (skipped {self.skipped}), failed {self.failed}, "
                f"remaining {self.remaining}, ETA {_clock(eta) if eta is not None else '?'}")

    def update(self, outcome: TrialOutcome) -> None:
        self.done += 1
        self.skipped += outcome.status == SKIPPED
        self.failed += outcome.status == FAILED
        what = f"{outcome.status}" + (f" ({outcome.kind}: {outcome.reason})" if outcome.status == FAILED else "")
        line = f"{outcome.trial_id}: {what}, {outcome.elapsed_s:.1f} s on {outcome.worker or '?'}"
        if self._bar is not None:
            self._bar.set_postfix_str(f"skipped {self.skipped}, failed {self.failed}", refresh=False)
            self._bar.update(1)
            if outcome.status == FAILED:
                self.say(f"campaign: {line}")
        else:
            self.say(f"campaign: {line}; {self.status()}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self.say(f"campaign: {self.status()} in {_clock(time.perf_counter() - self._t0)}")
