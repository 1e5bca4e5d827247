"""The ``cobra-twin`` command: argument parsing, verb dispatch, and the one place where a
:class:`~cobra_twin.errors.CobraTwinError` becomes a one-line message and an exit code.

Each verb is one module in this package exposing ``register(subparsers)``; adding a verb
is one new module and one line in ``_VERB_MODULES``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from cobra_twin import __version__
from cobra_twin.errors import CobraTwinError

# verb modules, in the order `--help` lists them
_VERB_MODULES: tuple[str, ...] = (
    "cobra_twin.cli.demo_cmd",
    "cobra_twin.cli.analyze_cmd",
    "cobra_twin.cli.replay_cmd",
    "cobra_twin.cli.calibrate_cmd",
    "cobra_twin.cli.report_cmd",
    "cobra_twin.cli.view_cmd",
    "cobra_twin.cli.campaign_cmd",
    "cobra_twin.cli.query_cmd",
    "cobra_twin.cli.sim_cmd",
    "cobra_twin.cli.study_cmd",
    "cobra_twin.cli.generate_cmd",
    "cobra_twin.cli.inspect_cmd",
    "cobra_twin.cli.calibration_cmd",
    "cobra_twin.cli.estimate_cmd",
    "cobra_twin.cli.contacts_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cobra-twin",
        description=(
            "Digital twin and data-replay analysis for the COBRA snake robot: run the "
            "PyBullet twin, generate synthetic field trials, ingest and inspect logs."
        ),
        epilog="Run 'cobra-twin VERB --help' for a verb's options.",
    )
    parser.add_argument("--version", action="version", version=f"cobra-twin {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an unexpected error (for a bug report)")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for name in _VERB_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def import_pybullet_quietly() -> None:
    """Import pybullet with its build banner discarded.

    Its import writes "pybullet build time: ..." on stderr, which would make every error
    two lines instead of one; it says nothing a user needs, so it goes to the null device.
    """
    if "pybullet" in sys.modules:
        return
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse ``argv`` (default ``sys.argv[1:]``), run the verb, return its code."""
    parser = build_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        import_pybullet_quietly()
        return int(args.func(args))
    except CobraTwinError as err:
        print(f"cobra-twin {args.verb}: error: {_one_line(err)}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"cobra-twin {args.verb}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`cobra-twin inspect LOG | head -1`): not an error of ours
        _silence_stdout()
        return 0
    except Exception as err:  # noqa: BLE001 - the one catch-all: a bug still gets one line
        if args.debug:
            raise
        print(f"cobra-twin {args.verb}: internal error: {type(err).__name__}: {_one_line(err)} "
              f"(a bug; rerun with --debug for the traceback)", file=sys.stderr)
        return 1


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text or type(err).__name__


def _silence_stdout() -> None:
    """Point stdout at the null device so the interpreter's final flush raises nothing."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
