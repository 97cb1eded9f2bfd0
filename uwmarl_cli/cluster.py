"""Stages on a Dask cluster: `--scheduler tcp://HOST:PORT` or `local:N`, one call for every stage.

A stage cuts its work into chunks (files, groups of runs) and calls `map_chunks`; with no
cluster the same call runs them in this process or a local process pool (`--jobs`), so a
stage has one code path. Results come back in input order, whoever computed them and
whenever they finished, so the client writes the same bytes as a local run. Workers read
inputs by path (a shared filesystem) and need only uwmarl installed, at the client's
version; Dask is the optional extra `uwmarl[dask]`, imported only when a scheduler is given.

A stage's options carry the `Scheduler`; the stage connects with `connect(options.scheduler)`.
A caller that runs several stages (`uwmarl run`) holds one `connect` open around them: a
stage's `connect` to the same scheduler inside it is that connection, so a LocalCluster is
started, and a remote one checked, once.

Faults: a chunk whose worker dies is run again on another worker by the scheduler (up to its
`distributed.scheduler.allowed-failures`, 3 by default); a chunk that raises something other
than a uwmarl error is retried `retries` times (Dask's own retries). A uwmarl error (a bad
file, a bad parameter) would only fail again, so it is raised at once.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import multiprocessing
import re
import sys
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from uwmarl_cli import __version__
from uwmarl_cli.errors import ConfigError, UwmarlError

C = TypeVar("C")
R = TypeVar("R")
T = TypeVar("T")

#: What the distributed scheduler costs per task (its documented order of magnitude).
TASK_OVERHEAD_S = 1e-3
#: How long to wait for a scheduler to answer, and for it to have a worker.
CONNECT_TIMEOUT_S = 5.0
#: Re-runs of a chunk that raised something other than a uwmarl error.
RETRIES = 2
_EXTRA = "pip install 'uwmarl[dask]'"
_ADDRESS = re.compile(r"tcp://(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})")


class ClusterError(UwmarlError):
    """The cluster cannot be used: no scheduler answers, no worker, another uwmarl, a chunk lost."""


@dataclass(frozen=True)
class Scheduler:
    """Where chunks run: a running Dask scheduler's `address`, or a LocalCluster of `local_workers` processes."""

    text: str  # as the user gave it
    origin: str  # what gave it, for errors: "`scheduler`" (the option), "campaign.toml: campaign.scheduler"
    address: str | None = None  # tcp://HOST:PORT
    local_workers: int = 0


@dataclass(frozen=True)
class Cluster:
    """A connected cluster whose every worker runs this uwmarl: the Dask client and the cores it offers."""

    client: Any  # distributed.Client
    address: str
    cores: int  # worker threads when connected


#: The connections `connect` holds open, by scheduler: a `connect` inside one of them reuses it.
_OPEN: dict[Scheduler, Cluster] = {}


@dataclass(frozen=True)
class _Failed:
    """A uwmarl error raised by a chunk, carried back as a value so that Dask does not retry it."""

    error: UwmarlError


def parse_scheduler(text: str | None, origin: str = "`scheduler`") -> Scheduler | None:
    """Parse `tcp://HOST:PORT` or `local:N`; None or "" is the local path (no cluster).

    Raises:
        ConfigError: the text is neither form, or Dask (the `uwmarl[dask]` extra) is not installed.
    """
    if not text:
        return None
    if text.startswith("local:"):
        count = text.removeprefix("local:")
        if not (count.isdigit() and int(count) >= 1):
            raise ConfigError(f"{origin} {text!r}: local:N needs N >= 1 worker processes")
        spec = Scheduler(text, origin, local_workers=int(count))
    else:
        match = _ADDRESS.fullmatch(text)
        if match is None or not 1 <= int(match["port"]) <= 65535:
            raise ConfigError(
                f"{origin} {text!r}: give tcp://HOST:PORT (a running `dask scheduler`) "
                "or local:N (N worker processes on this machine)"
            )
        spec = Scheduler(text, origin, address=text)
    _distributed(spec)
    return spec


def _distributed(spec: Scheduler) -> Any:
    """The `distributed` module, or a one-line error saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise ConfigError(f"{spec.origin} {spec.text}: needs Dask; install the extra: {_EXTRA}") from None
    return distributed


@contextlib.contextmanager
def connect(scheduler: Scheduler | None, timeout_s: float = CONNECT_TIMEOUT_S) -> Iterator[Cluster | None]:
    """Connect to the scheduler (starting a LocalCluster for `local:N`) and check its workers; None gives None.

    Everything is checked before a stage does any work: the scheduler answers within
    `timeout_s`, has a worker within `timeout_s`, and every worker runs this uwmarl version.
    Inside a `connect` to the same scheduler, this is that connection (checked once, closed by it).

    Raises:
        ClusterError: no scheduler answered, it has no worker, or a worker runs another uwmarl.
    """
    if scheduler is None:
        yield None
        return
    if scheduler in _OPEN:
        yield _OPEN[scheduler]
        return
    distributed = _distributed(scheduler)
    where = f"{scheduler.origin} {scheduler.text}"
    with contextlib.ExitStack() as stack:
        address = scheduler.address
        if address is None:
            import dask

            # No dashboard, so no one would see the workers' profiles: sampling every thread's
            # stack 100 times a second would only take CPU from the chunks.
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                local = distributed.LocalCluster(
                    n_workers=scheduler.local_workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    # The scheduler's HTTP routes (health, metrics) on a free loopback port,
                    # never the fixed 8787 another cluster on this machine may hold.
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    silence_logs=logging.ERROR,
                )
            stack.callback(local.close)
            address = str(local.scheduler_address)
        try:
            client = distributed.Client(address, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(
                f"{where}: no Dask scheduler answered within {timeout_s:g} s ({_line(exc)})"
            ) from None
        stack.callback(client.close)
        try:
            client.wait_for_workers(1, timeout=timeout_s)
        except (OSError, TimeoutError):
            raise ClusterError(
                f"{where}: the scheduler has no worker after {timeout_s:g} s; "
                f"start one with `dask worker {address}` on each machine"
            ) from None
        _check_versions(client, where)
        _OPEN[scheduler] = Cluster(client, address, sum(client.nthreads().values()))
        stack.callback(_OPEN.pop, scheduler)
        yield _OPEN[scheduler]


def _check_versions(client: Any, where: str) -> None:
    """Raise `ClusterError` naming every worker whose installed uwmarl is not this one's."""
    reported = client.get_versions(packages=["uwmarl"])[
        "workers"
    ]  # a worker that failed to answer is left out
    # Every worker's address, and the names of those the scheduler describes (some versions only a few).
    names = {addr: info.get("name") for addr, info in client.scheduler_info()["workers"].items()}
    odd = []
    for addr in sorted(client.nthreads()):
        name = names.get(addr)
        label = addr if name is None or str(name) == addr else f"{name} ({addr})"
        if addr not in reported:
            odd.append(f"{label} did not say which it runs")
            continue
        found = reported[addr]["packages"].get("uwmarl")
        if found != __version__:
            odd.append(f"{label} has {found or 'none installed'}")
    if odd:
        raise ClusterError(
            f"{where}: every worker must run uwmarl {__version__} like this one, but {'; '.join(odd)}"
        )


def _line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def split_chunks(
    items: Sequence[T],
    cores: int,
    item_s: float,
    *,
    per_core: int = 4,
    overhead_share: float = 0.01,
) -> list[list[T]]:
    """Cut `items` into contiguous chunks, in order, that keep the per-task overhead negligible.

    Each chunk holds enough items (taking about `item_s` each) for `TASK_OVERHEAD_S` to be at
    most `overhead_share` of its time; up to `per_core` chunks per core balance the load and
    bound what a worker that dies takes with it. Sizes differ by at most one item.
    """
    if not items:
        return []
    # As many chunks as the work holds chunks of at least TASK_OVERHEAD_S / overhead_share seconds.
    long_enough = int(len(items) * item_s * overhead_share / TASK_OVERHEAD_S)
    count = max(1, min(max(1, cores) * per_core, len(items), long_enough))
    size, extra = divmod(len(items), count)
    chunks, lo = [], 0
    for k in range(count):
        hi = lo + size + (k < extra)
        chunks.append(list(items[lo:hi]))
        lo = hi
    return chunks


def map_chunks(
    func: Callable[[C], R],
    chunks: Sequence[C],
    *,
    cluster: Cluster | None = None,
    jobs: int = 1,
    retries: int = RETRIES,
    progress: Callable[[int], None] | None = None,
) -> list[R]:
    """Return `[func(chunk) for chunk in chunks]`, computed on `cluster`, a pool of `jobs` processes or here.

    `func` must pickle (a top-level function, or a `functools.partial` of one); on a cluster
    or in a pool it runs on one core per chunk. `progress` is called with each chunk's index
    as the chunk finishes, once per chunk.

    Raises:
        UwmarlError: the first a chunk raised (the remaining chunks are cancelled).
        ClusterError: every worker that ran a chunk died (the scheduler gave it up).
    """
    if cluster is not None:
        return _on_cluster(cluster, func, chunks, retries, progress)
    if jobs <= 1 or len(chunks) <= 1:
        results = []
        for index, chunk in enumerate(chunks):
            results.append(func(chunk))
            if progress is not None:
                progress(index)
        return results
    return _in_pool(func, chunks, jobs, progress)


def _run_chunk(func: Callable[[C], R], chunk: C) -> R | _Failed:
    """Run one chunk away from the client, on one core; a uwmarl error comes back as a value."""
    # The worker's threads (or the pool's processes) are the parallelism: a numba kernel that
    # also took every core would oversubscribe them (Dask keeps OpenMP to one thread for the
    # same reason). Unpickling `func` imported its modules: a chunk without numba does not pay
    # for importing it.
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.set_num_threads(1)
    try:
        return func(chunk)
    except UwmarlError as exc:
        return _Failed(exc)


def _in_pool(
    func: Callable[[C], R], chunks: Sequence[C], jobs: int, progress: Callable[[int], None] | None
) -> list[R]:
    results: dict[int, R] = {}
    with concurrent.futures.ProcessPoolExecutor(min(jobs, len(chunks)), mp_context=_pool_context()) as pool:
        index = {pool.submit(_run_chunk, func, chunk): i for i, chunk in enumerate(chunks)}
        try:
            for future in concurrent.futures.as_completed(index):
                results[index[future]] = _unwrap(future.result())
                if progress is not None:
                    progress(index[future])
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return [results[i] for i in range(len(chunks))]


def _pool_context() -> multiprocessing.context.BaseContext:
    """The platform's way to start pool processes (fork on Linux: the cheapest), unless numba is loaded.

    numba's OpenMP threading layer aborts a child forked after a parallel kernel ran in the
    parent; a fresh interpreter (which, like Dask's workers, re-imports a script's main module)
    has no such state.
    """
    if "numba" not in sys.modules:
        return multiprocessing.get_context()
    fresh = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    return multiprocessing.get_context(fresh)


def _on_cluster(
    cluster: Cluster,
    func: Callable[[C], R],
    chunks: Sequence[C],
    retries: int,
    progress: Callable[[int], None] | None,
) -> list[R]:
    from distributed import KilledWorker, as_completed

    # Keys of this call alone, one per chunk: a chunk is computed once and never taken for
    # another call's, even of the same function on equal arguments.
    token = uuid.uuid4().hex
    name = getattr(func, "__name__", None) or getattr(getattr(func, "func", None), "__name__", "chunk")
    keys = [f"uwmarl-{name}-{token}-{i}" for i in range(len(chunks))]
    futures = cluster.client.map(
        _run_chunk, [func] * len(chunks), chunks, key=keys, retries=retries, pure=False
    )
    pending = dict(zip(keys, futures, strict=True))
    position = {key: i for i, key in enumerate(keys)}
    del futures
    results: dict[int, R] = {}
    try:
        # Results are fetched as they finish, on the client's event loop: no round trip per chunk.
        done = as_completed(
            list(pending.values()), loop=cluster.client.loop, with_results=True, raise_errors=False
        )
        for future, outcome in done:
            i = position[future.key]
            if future.status != "finished":
                try:
                    future.result()  # raises the chunk's error, after its retries
                except KilledWorker as exc:
                    raise ClusterError(
                        f"chunk {i + 1} of {len(chunks)}: {exc.allowed_failures + 1} worker(s) died running it "
                        f"(the last: {exc.last_worker.address}); out of memory? see that worker's log"
                    ) from None
            results[i] = _unwrap(outcome)
            # The client holds the result now: let the worker drop it, so that a worker lost
            # later does not make the scheduler compute it again.
            pending.pop(future.key).release()
            if progress is not None:
                progress(i)
    except BaseException:
        cluster.client.cancel(list(pending.values()))
        raise
    return [results[i] for i in range(len(chunks))]


def _unwrap(outcome: Any) -> Any:
    if isinstance(outcome, _Failed):
        raise outcome.error
    return outcome


__all__ = [
    "CONNECT_TIMEOUT_S",
    "RETRIES",
    "TASK_OVERHEAD_S",
    "Cluster",
    "ClusterError",
    "Scheduler",
    "connect",
    "map_chunks",
    "parse_scheduler",
    "split_chunks",
]
