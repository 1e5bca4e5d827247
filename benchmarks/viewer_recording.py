"""What ``trial.rrd`` costs: time to write it from a result folder, and its size per log second.

    python benchmarks/viewer_recording.py RESULT_DIR [RESULT_DIR ...]

For each result folder of ``analyze`` / ``demo`` (its log named in ``metrics.json``): the wall
time of :func:`cobra_twin.viewer.write_recording` (the images decoded from the log, so the
log is opened), beside a same-run reference, opening the same log with ``open_trial`` alone
(what any reader of it pays), and the ratio; the file's bytes and bytes per log second.
Targets (issue 14): the demo with its two recordings under 180 s; the file bounded (here
under 400 kB per log second at the default 2 Hz image). The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from cobra_twin.ingest import open_trial
from cobra_twin.viewer import inputs_from_folder, write_recording


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", type=Path, nargs="+", metavar="RESULT_DIR")
    args = ap.parse_args()
    rows = []
    for folder in args.folders:
        source = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))["source"]
        t0 = time.perf_counter()
        open_trial(source)
        ref_s = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            summary = write_recording(folder, out=Path(tmp) / "trial.rrd")
            rec_s = time.perf_counter() - t0
        duration = inputs_from_folder(folder, images=False).hw.duration_s
        rows.append({"trial": folder.name, "recording_wall_s": rec_s, "reference_open_trial_wall_s": ref_s,
                     "ratio_to_reference": rec_s / ref_s, "rrd_bytes": summary.n_bytes, "log_s": duration,
                     "bytes_per_log_s": summary.bytes_per_log_s, "n_images": summary.n_images})
        print(f"{folder.name}: {rec_s:.1f} s to write ({rec_s / ref_s:.2f}x opening its log, {ref_s:.1f} s), "
              f"{summary.n_bytes} bytes, {summary.bytes_per_log_s / 1e3:.0f} kB per log second, "
              f"{summary.n_images} images")
    print(json.dumps({"trials": rows, "recording_wall_s_total": sum(r["recording_wall_s"] for r in rows),
                      "target_demo_wall_s": 180.0, "target_bytes_per_log_s": 400_000}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
