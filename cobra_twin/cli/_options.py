"""Options several verbs share, declared once so that their names and help agree."""

from __future__ import annotations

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
