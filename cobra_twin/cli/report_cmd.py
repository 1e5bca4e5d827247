"""``cobra-twin report RESULT_DIR``: rebuild the HTML reports from saved results, re-running nothing."""

from __future__ import annotations

import argparse
from pathlib import Path

_HELP = """\
Rebuild report.html from a result folder alone (nothing is re-run, the log is not needed):
given the --out folder of analyze or demo, every trial folder in it gets its page again and
the folder gets the page of the set; given one trial's folder, that trial's page.

The pages are self-contained (figures embedded, plotly inline, no network): open them from
the file. Every string from a log is escaped; nothing in a report runs code from the log."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("report", help="rebuild the HTML reports from saved results", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("result_dir", type=Path, metavar="RESULT_DIR",
                   help="the --out folder of analyze/demo, or one trial's result folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cobra_twin.reports.folder import is_result_folder
    from cobra_twin.reports.html import write_reports, write_trial_report

    folder: Path = args.result_dir
    pages = [write_trial_report(folder)] if is_result_folder(folder) else write_reports(folder)
    for page in pages:
        print(page)
    return 0
