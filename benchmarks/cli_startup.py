"""How long the command takes to answer ``--help``: the imports before any work.

    python benchmarks/cli_startup.py [--repeats 5]

Wall time (best of N) of ``cobra-twin --help`` and ``cobra-twin inspect --help`` in fresh
processes, beside a same-run reference: a bare interpreter that imports numpy (what any
verb needs), and the ratio to it, so a reader can tell the code from the machine. Target
(issue 11, 16): under 1 s each. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time


def best_wall_s(argv: list[str], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    py = sys.executable
    ref = best_wall_s([py, "-c", "import numpy"], args.repeats)
    top = best_wall_s([py, "-m", "cobra_twin", "--help"], args.repeats)
    verb = best_wall_s([py, "-m", "cobra_twin", "inspect", "--help"], args.repeats)
    print(f"reference (python -c 'import numpy'): {ref:.3f} s")
    print(f"cobra-twin --help: {top:.3f} s ({top / ref:.1f}x the reference)")
    print(f"cobra-twin inspect --help: {verb:.3f} s ({verb / ref:.1f}x the reference)")
    print(json.dumps({"help_wall_s": top, "inspect_help_wall_s": verb, "reference_import_numpy_wall_s": ref,
                      "help_ratio_to_reference": top / ref, "inspect_help_ratio_to_reference": verb / ref,
                      "target_wall_s": 1.0}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
