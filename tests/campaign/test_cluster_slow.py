"""The campaign on clusters it did not start: a separately started ``dask scheduler`` with two
``dask worker`` processes (``--scheduler``), a worker killed in the middle of a campaign, and
a campaign interrupted (Ctrl-C) and resumed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cobra_twin.campaign import CampaignResult, TrialOutcome, find_catalog, read_catalog, run_campaign
from cobra_twin.campaign.progress import CampaignProgress
from cobra_twin.campaign.query import run_query

from .conftest import BAD, GOOD, OPTIONS, make_campaign

pytestmark = pytest.mark.slow
DASK = str(Path(sys.executable).with_name("dask"))


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    """Stop the processes this test started (SIGTERM, then SIGKILL after 20 s)."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.fixture
def scheduler_with_two_workers(tmp_path: Path) -> Iterator[tuple[str, list[str]]]:
    """``dask scheduler`` on a free port and two ``dask worker`` processes; (address, worker names)."""
    info = tmp_path / "scheduler.json"
    logs = [open(tmp_path / f"{n}.log", "wb") for n in ("scheduler", "worker-1", "worker-2")]  # noqa: SIM115
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
                               "127.0.0.1:0", "--scheduler-file", str(info)], stdout=logs[0], stderr=logs[0])]
    try:
        deadline = time.monotonic() + 60
        while not (info.is_file() and info.read_text().strip().endswith("}")):
            assert time.monotonic() < deadline and procs[0].poll() is None, (tmp_path / "scheduler.log").read_text()
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        names = ["ext-worker-1", "ext-worker-2"]
        for name, log in zip(names, logs[1:], strict=True):
            procs.append(subprocess.Popen([DASK, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--name", name, "--no-dashboard", "--memory-limit", "2GiB"],
                                          stdout=log, stderr=log))
        yield address, names
    finally:
        _stop(procs[::-1])
        for log in logs:
            log.close()


def test_campaign_on_a_separately_started_scheduler(campaign_logs: dict[str, Path], tmp_path: Path,
                                                    scheduler_with_two_workers: tuple[str, list[str]]) -> None:
    from distributed import Client

    address, names = scheduler_with_two_workers
    with Client(address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=120)
        workers = {w: i["name"] for w, i in client.scheduler_info()["workers"].items()}
    assert sorted(workers.values()) == names
    folder = make_campaign(campaign_logs, tmp_path / "trials")
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "cobra_twin", "campaign", str(folder), "--out", str(out),
                          "--scheduler", address, "--sensors", "imu", "--json"],
                         capture_output=True, text=True, timeout=600, env=os.environ.copy())
    assert run.returncode == len(BAD), run.stderr
    assert f"on 2 worker(s) at {address}" in run.stderr
    summary = json.loads(run.stdout.splitlines()[-1])
    by_id = {t["trial_id"]: t for t in summary["trials"]}
    assert {k: v["status"] for k, v in by_id.items()} == {**{g: "ok" for g in GOOD}, **{b: "failed" for b in BAD}}
    assert {t["worker"] for t in summary["trials"]} <= set(workers)  # every task ran on the external workers
    assert sorted(r[0] for r in run_query(out, "SELECT trial_id FROM trials").rows) == sorted(GOOD)
    assert sorted(r[0] for r in run_query(out, "SELECT trial_id FROM failures").rows) == sorted(BAD)


def _trial_keys(processing: dict[str, list[str]]) -> dict[str, list[str]]:
    return {w: [str(k) for k in keys if str(k).startswith("cobra-trial-")] for w, keys in processing.items()}


def test_a_worker_killed_mid_campaign_loses_nothing(campaign_logs: dict[str, Path], tmp_path: Path) -> None:
    import logging

    from distributed import Client, LocalCluster

    folder = make_campaign(campaign_logs, tmp_path / "trials", GOOD)
    out = tmp_path / "out"
    results: list[CampaignResult] = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)
        runner = threading.Thread(target=lambda: results.append(
            run_campaign([folder], out, OPTIONS, scheduler=cluster.scheduler_address)))
        runner.start()
        deadline = time.monotonic() + 120
        while not any(_trial_keys(client.processing()).values()):
            assert time.monotonic() < deadline and runner.is_alive()
            time.sleep(0.1)
        time.sleep(1.5)  # well into the analysis (a trial takes several seconds)
        busy = {w: k for w, k in _trial_keys(client.processing()).items() if k}
        victim, keys = next(iter(busy.items()))
        os.kill(pids[victim], signal.SIGKILL)
        runner.join(timeout=600)
    assert results, "the campaign did not finish"
    result = results[0]
    lost = {k.removeprefix("cobra-trial-").rsplit("-", 1)[0] for k in keys}
    by_id = {o.trial_id: o for o in result.outcomes}
    assert {o.status for o in result.outcomes} == {"ok"}  # the lost trials ran again elsewhere
    assert all(by_id[t].worker != victim for t in lost)
    # nothing half-written: the catalog is whole and every file in it reads; no temporary folders
    assert find_catalog(out) == out / "catalog"
    for f in (out / "catalog").rglob("*.parquet"):
        pq.read_table(f)
    assert sorted(r[0] for r in run_query(out, "SELECT trial_id FROM trials").rows) == sorted(GOOD)
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    assert sorted(p.name for p in (out / "results").iterdir()) == sorted(GOOD)
    assert all((out / "results" / t / ".complete").is_file() for t in GOOD)


class _InterruptAfter(CampaignProgress):
    """Progress that presses Ctrl-C once ``n`` trials have finished."""

    def __init__(self, total: int, n: int) -> None:
        super().__init__(total)
        self.n = n

    def update(self, outcome: TrialOutcome) -> None:
        super().update(outcome)
        if self.done >= self.n:
            raise KeyboardInterrupt


def test_an_interrupted_campaign_resumes_where_it_was(campaign_logs: dict[str, Path], tmp_path: Path) -> None:
    folder = make_campaign(campaign_logs, tmp_path / "trials", ("sand", *BAD))
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_campaign([folder], out, OPTIONS, n_workers=1, progress=_InterruptAfter(3, 1))
    saved = read_catalog(out)
    done = [r["trial_id"] for r in (*saved.trials, *saved.failures)]
    assert len(done) == 1  # the one trial finished before Ctrl-C is in the catalog
    resumed = run_campaign([folder], out, OPTIONS, n_workers=1)
    status = {o.trial_id: o.status for o in resumed.outcomes}
    assert status[done[0]] == "skipped"
    assert sorted(k for k, v in status.items() if v != "skipped") == sorted({"sand", *BAD} - set(done))
