"""What the HTML reports cost on top of an analysis: rebuilding every page of a result folder.

Runs ``cobra-twin report DIR`` (every trial's page and the set's page, from the saved results
only) in a fresh process, beside a same-run reference workload (a fresh interpreter that
imports matplotlib and plotly and draws one small figure of each: the floor any report pays),
and prints both with their ratio and the pages' sizes. Timings on a shared 2-core machine are
noisy; the ratio is what to compare between runs.

Usage: ``python benchmarks/report_cost.py DIR`` where DIR is the ``--out`` folder of
``cobra-twin demo`` or ``analyze``. The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

_REFERENCE = """
import io
import plotly.graph_objects as go, plotly.io as pio
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
fig = Figure(); FigureCanvasAgg(fig); fig.add_subplot(1, 1, 1).plot([0, 1], [0, 1]); fig.savefig(io.BytesIO())
pio.to_json(go.Figure([go.Scatter(x=[0, 1], y=[0, 1])]))
"""

#: The target: the reports add well under the demo's 3-minute budget (the analysis of the
#: two sample trials takes about a minute on an idle machine).
TARGET_WALL_S = 30.0


def _wall(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path, help="the --out folder of cobra-twin demo or analyze")
    args = ap.parse_args()
    ref = _wall([sys.executable, "-c", _REFERENCE])
    rep = _wall([sys.executable, "-m", "cobra_twin", "report", str(args.results)])
    pages = sorted(args.results.glob("*/report.html")) + [args.results / "report.html"]
    sizes = [p.stat().st_size / 1e6 for p in pages if p.is_file()]
    print(f"reference (import matplotlib + plotly, one figure each): {ref:.2f} s")
    print(f"cobra-twin report {args.results}: {rep:.2f} s for {len(sizes)} pages ({rep / ref:.1f}x the reference), "
          f"{sum(sizes):.1f} MB in all (plotly.js inlined in each trial page)")
    print(json.dumps({"report_wall_s": rep, "report_wall_target_s": TARGET_WALL_S, "reference_wall_s": ref,
                      "report_ratio_to_reference": rep / ref, "n_pages": len(sizes),
                      "pages_total_mb": sum(sizes), "largest_page_mb": max(sizes, default=0.0)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
