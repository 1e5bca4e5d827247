"""Options several verbs share, declared once so that their names and help agree."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

TOPIC_MAP_HELP = ("YAML file of 'role: topic' pairs for logs whose topic names differ from the contract "
                  "(see the README, 'the topic map')")
CALIBRATION_HELP = ("sensor calibration (body frame, T_body_imu, T_body_odom, cameras, time offsets, noise) "
                    "over what the log implies; `cobra-twin calibration LOG` prints a starting file")


def add_topic_map(p: Any) -> None:
    p.add_argument("--topic-map", type=Path, default=None, metavar="YAML", help=TOPIC_MAP_HELP)


def add_calibration(p: Any, help_text: str = CALIBRATION_HELP) -> None:
    p.add_argument("--calibration", type=Path, default=None, metavar="YAML", help=help_text)

STRICT_HELP = "exit with code 4 when any figure was computed from degraded input"


def add_strict(p: Any) -> None:
    p.add_argument("--strict", action="store_true", help=STRICT_HELP)


def finish_verdict(verdict: Any, strict: bool, quiet: bool) -> int:
    """Print a one-stage verb's degraded reasons (unless ``quiet``) and return its exit code."""
    if verdict.degraded and not quiet:
        for reason in verdict.reasons:
            print(f"DEGRADED: {reason}")
    if strict and verdict.degraded:
        print(f"cobra-twin: {len(verdict.reasons)} defect(s) in the input behind these figures (--strict)",
              file=sys.stderr)
        return 4
    return 0
