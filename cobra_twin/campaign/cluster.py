"""The Dask cluster a campaign runs on: a ``LocalCluster`` by default, or a scheduler's address.

Local workers are processes with one thread each (the analysis holds the GIL in numpy-light
loops; one trial per process is what scales) under a nanny, which restarts a worker that dies.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from cobra_twin import __version__
from cobra_twin.errors import ConfigError

if TYPE_CHECKING:
    from distributed import Client

CONNECT_TIMEOUT_S = 20.0
WORKER_WAIT_S = 60.0


def _platform_version() -> str:
    import cobra_twin

    return cobra_twin.__version__


def check_workers(client: Client) -> int:
    """Refuse a cluster whose workers run another cobra-twin; returns how many workers there are.

    Raises
    ------
    ConfigError
        A worker imports another version of cobra_twin (its results would not match the
        skip keys), or cannot import it at all.
    """
    try:
        versions = client.run(_platform_version, on_error="raise")
    except Exception as err:  # noqa: BLE001 - whatever the worker raised, the fix is the same
        raise ConfigError(f"the Dask workers cannot import cobra_twin ({type(err).__name__}: {err}); install "
                          f"cobra-twin {__version__} where the workers run") from err
    wrong = {w: v for w, v in versions.items() if v != __version__}
    if wrong:
        w, v = next(iter(wrong.items()))
        raise ConfigError(f"Dask worker {w} runs cobra-twin {v}, this client {__version__} "
                          f"({len(wrong)} of {len(versions)} workers differ); install one version everywhere")
    return len(versions)


@contextmanager
def local_client(n_workers: int, memory_limit: str = "auto") -> Iterator[Client]:
    """A ``LocalCluster`` of ``n_workers`` single-threaded worker processes, and its client.

    The scheduler and dashboard listen on free ports (``:0``), so that several campaigns can
    run on one machine.
    """
    from distributed import Client, LocalCluster

    if n_workers < 1:
        raise ConfigError(f"--workers {n_workers}: give at least 1 worker process")
    # distributed's constructors are unannotated
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,  # type: ignore[no-untyped-call]
                           dashboard_address=":0", memory_limit=memory_limit, silence_logs=logging.WARNING)
    with cluster, Client(cluster) as client:  # type: ignore[no-untyped-call]
        yield client


@contextmanager
def remote_client(address: str, wait_s: float = WORKER_WAIT_S) -> Iterator[Client]:
    """A client of the scheduler at ``address``, once at least one worker has joined it.

    Raises
    ------
    ConfigError
        The scheduler cannot be reached, or no worker joins it within ``wait_s``.
    """
    from distributed import Client

    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as err:
        raise ConfigError(f"--scheduler {address}: cannot reach a Dask scheduler there ({err}); start one with "
                          f"`dask scheduler` and give the tcp://HOST:PORT it prints") from err
    try:
        try:
            client.wait_for_workers(1, timeout=wait_s)
        except TimeoutError as err:
            raise ConfigError(f"--scheduler {address}: no worker joined within {wait_s:g} s; start workers with "
                              f"`dask worker {address}`") from err
        yield client
    finally:
        client.close()  # type: ignore[no-untyped-call]


@contextmanager
def campaign_client(scheduler: str | None, n_workers: int | None, n_trials: int) -> Iterator[Client]:
    """The cluster a campaign asked for: ``scheduler``'s, else a local one of ``n_workers``
    (default: one per core, no more than there are trials)."""
    if scheduler is not None:
        with remote_client(scheduler) as client:
            yield client
        return
    n = n_workers if n_workers is not None else max(1, min(os.cpu_count() or 1, n_trials))
    with local_client(n) as client:
        yield client
