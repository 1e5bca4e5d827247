"""The one exception tree of cobra_twin; the CLI maps every member to a one-line message."""

from __future__ import annotations


class CobraTwinError(Exception):
    """Root of every error the platform raises on purpose.

    Messages name the thing at fault (topic, file, value, limit) and, where there is one,
    the fix. ``exit_code`` is what the CLI returns for it.
    """

    exit_code: int = 2


class ConfigError(CobraTwinError):
    """A value passed in (CLI flag, YAML file, parameter) is out of range or malformed."""


class ModelError(CobraTwinError):
    """The robot model cannot be built from the spec given."""


class SimulationError(CobraTwinError):
    """The PyBullet twin failed or diverged."""


class DatasetError(CobraTwinError):
    """A synthetic trial could not be generated or written."""


class IngestError(CobraTwinError):
    """A log could not be read into a Trial."""

    exit_code = 3


class MissingRoleError(IngestError):
    """A role the analysis requires has no readable topic in the log."""


class AmbiguousTopicError(IngestError):
    """Several topics could serve one role and the topic map does not say which."""


class EstimationError(CobraTwinError):
    """State estimation (VO, EKF) or its evaluation failed."""


class ContactError(CobraTwinError):
    """Contact inference failed."""


class LocomotionError(CobraTwinError):
    """Gait segmentation or the per-cycle locomotion figures cannot be computed from a run."""


class DegradedResultError(CobraTwinError):
    """A figure was computed from degraded input and the caller asked for ``--strict``."""

    exit_code = 4


class ReplayError(CobraTwinError):
    """Replaying a trial through the twin failed."""


class ReportError(CobraTwinError):
    """A report or recording could not be produced."""
