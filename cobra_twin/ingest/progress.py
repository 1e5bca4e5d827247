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
