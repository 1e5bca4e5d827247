"""The progress a long piece of work reports, stage by stage (a front end draws the bar).

Ingest reports its one stage, "read", counted in messages; the analysis's later stages
(:mod:`cobra_twin.pipeline.progress`) report to the same object.
"""

from __future__ import annotations

from typing import Protocol


class StageProgress(Protocol):
    """What long work reports its progress to (``update`` has the shape of ``tqdm.update``)."""

    def stage(self, name: str, units: int | None = None) -> None:
        """Stage ``name`` starts; ``units``: how many units its ``update`` calls will add up to,
        where that is known."""
        ...

    def update(self, n: int = 1) -> object:
        """``n`` units of the current stage done."""
        ...


class NoProgress:
    """A :class:`StageProgress` that reports nowhere (what work is told when nobody watches)."""

    def stage(self, name: str, units: int | None = None) -> None:
        pass

    def update(self, n: int = 1) -> None:
        pass


def reporting_to(progress: StageProgress | None) -> StageProgress:
    """``progress``, or a :class:`NoProgress` for None: work reports without asking who listens."""
    return progress if progress is not None else NoProgress()
