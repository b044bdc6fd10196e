"""Sweeps on a Dask cluster (issue #12 item 5, "beyond one machine").

Each design point's trials are cut into chunks (:class:`exo_study.sweep.Chunk`, ``--chunk-trials``
trials of every condition and law); each chunk is one Dask task, :func:`exo_study.sweep.run_chunk`
on a worker. Results stream back in the order they finish (``as_completed``) and each chunk is
written as it arrives (``<out>/chunks/point_NNNN_trials_S-E.parquet``, a temporary file then a
rename), so a killed client keeps every chunk it received and a rerun into the same folder
computes only the chunks that are missing. A killed worker loses only the chunk it was running:
the scheduler gives that task to another worker (``distributed.scheduler.allowed-failures``, 3
deaths of a task's workers before the task is given up, then :class:`SweepClusterError`). The
final table is the serial path's (:func:`exo_study.sweep.run_sweep`): the same rows, values and
order (tested).

The cluster (:class:`ClusterOptions`) is either a local one the command starts itself
(``LocalCluster``, no dashboard, closed at the end: ``--workers`` workers of one thread each, by
default threads of this process, the in-process cluster; ``--worker-kind processes`` for separate
worker processes, the only kind where killing a worker is survivable) or an existing one
(``--scheduler tcp://HOST:PORT``), whose workers must have this project installed (they import
:mod:`exo_sim`). The connection is made, with a bounded timeout, before any simulation.

Why threads by default (``bench/bench_sweep_dask.py``, 2-core VM, loaded by other jobs, same run):
the compiled kernel releases the GIL (``nogil``), so two worker threads, each running the kernel
on one thread, reach 0.97-1.04 x the serial path's throughput (which runs the kernel on both
cores), while two worker processes reach 0.79-0.83 x (their results travel through the
scheduler, and each process holds its own copy of the conditions and kernel).
"""

from __future__ import annotations

import enum
import os
import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from exo_dynamics.errors import ExoError, ParameterError

from .sweep import CHUNKS_DIR, Chunk, SweepRun, SweepSpec, chunk_plan, existing_chunks, finish_sweep, \
    prepare_out, run_chunk, write_table_atomic

#: The topic on which a worker reports that it started a chunk (``Worker.log_event``).
STARTED_TOPIC = "exo-sweep-chunk-started"
#: Default trials per chunk (of every condition and law of a point): tenths of a second of compiled
#: work per task here; 20 and 60 measured alike (bench/bench_sweep_dask.py).
DEFAULT_CHUNK_TRIALS = 20
_ADDRESS = re.compile(r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-]*):(\d{1,5})")


class SweepClusterError(ExoError, RuntimeError):
    """The cluster cannot be reached or started, or a chunk could not be computed on it."""


class WorkerKind(enum.Enum):
    """What a local cluster's workers are: threads of this process (default) or separate processes."""

    PROCESSES = "processes"
    THREADS = "threads"


def parse_scheduler_address(text: str) -> str:
    """``tcp://HOST:PORT`` checked (host name, IPv4 or [IPv6]; PORT 1..65535), else ParameterError."""
    m = _ADDRESS.fullmatch(str(text).strip())
    if m is None or not 1 <= int(m[2]) <= 65535:
        raise ParameterError(f"--scheduler: expected a Dask scheduler address tcp://HOST:PORT "
                             f"(PORT 1..65535), got {text!r}")
    return m[0]


#: The largest first frame a Dask scheduler's handshake plausibly has, bytes (it is a few hundred).
HANDSHAKE_MAX_BYTES = 1 << 20


def probe_scheduler(address: str, timeout_s: float) -> None:
    """Check, within ``timeout_s`` in all, that a Dask scheduler answers at ``address``.

    A Dask scheduler speaks first: on a new connection it sends its handshake (an 8-byte
    little-endian length, then that many bytes). Dask's own client bounds only the TCP connect,
    so a port that accepts and never answers hung it past ``--connect-timeout``, and an HTTP
    server's reply was read as a frame length ("HTTP/1.1" = 3.07 EiB) and ended in a traceback.
    Here the connect, the length and the first frame are each read against one deadline.

    Raises
    ------
    SweepClusterError
        Nothing listening, no answer within the time, or an answer that is not Dask's (said so,
        with its first bytes).
    """
    import socket
    import struct
    import time

    m = _ADDRESS.fullmatch(address)
    host, port = m[1].strip("[]"), int(m[2])
    deadline = time.monotonic() + timeout_s

    def left() -> float:
        return max(1e-3, deadline - time.monotonic())

    def fail(got: str) -> SweepClusterError:
        return SweepClusterError(f"--scheduler: expected a Dask scheduler answering at {address} within "
                                 f"{timeout_s:g} s (--connect-timeout), got {got}")

    try:
        sock = socket.create_connection((host, port), timeout=left())
    except socket.timeout:
        raise fail("no connection") from None
    except OSError as exc:
        raise fail(f"no connection ({exc.strerror or type(exc).__name__})") from None
    with sock:
        def read(n: int) -> bytes:
            buf = b""
            while len(buf) < n:
                sock.settimeout(left())
                try:
                    chunk = sock.recv(n - len(buf))
                except socket.timeout:
                    raise fail("a connection that accepted and then said nothing" if not buf else
                               f"a handshake cut short after {len(buf)} bytes") from None
                except OSError as exc:
                    raise fail(f"a connection that failed ({exc.strerror or type(exc).__name__})") from None
                if not chunk:
                    raise fail("a connection closed without a handshake" if not buf else
                               f"a handshake cut short after {len(buf)} bytes")
                buf += chunk
            return buf

        head = read(8)
        (n,) = struct.unpack("<Q", head)
        if not 0 < n <= HANDSHAKE_MAX_BYTES:
            kind = " (an HTTP server?)" if head.startswith(b"HTTP") else ""
            raise fail(f"an answer that is not a Dask handshake{kind}: it begins {head!r}")
        read(n)


def _count(name: str, value, lo: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ParameterError(f"{name}: expected an integer >= {lo}, got {value!r}")
    return value


@dataclass(frozen=True)
class ClusterOptions:
    """Where the chunks run.

    Attributes
    ----------
    scheduler : str or None
        ``tcp://HOST:PORT`` of an existing scheduler; None: a local cluster started here.
    workers : int
        Workers of the local cluster (default: this machine's cores).
    kind : WorkerKind
        The local cluster's workers as threads of this process (default) or as processes (one
        thread each).
    connect_timeout_s : float
        How long to wait for the scheduler (or the local cluster's start), s.
    kernel_threads : int or None
        Threads the compiled kernel uses inside each chunk (None: numba's default, every core).
    """

    scheduler: str | None = None
    workers: int = os.cpu_count() or 1
    kind: WorkerKind = WorkerKind.THREADS
    connect_timeout_s: float = 10.0
    kernel_threads: int | None = 1

    def __post_init__(self) -> None:
        if self.scheduler is not None:
            object.__setattr__(self, "scheduler", parse_scheduler_address(self.scheduler))
        _count("--workers", self.workers)
        if not isinstance(self.kind, WorkerKind):
            raise ParameterError(f"kind: expected a WorkerKind, got {self.kind!r}")
        t = self.connect_timeout_s
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t <= 600:
            raise ParameterError(f"--connect-timeout: expected seconds in (0, 600], got {t!r}")
        if self.kernel_threads is not None:
            _count("kernel_threads", self.kernel_threads)

    @property
    def label(self) -> str:
        if self.scheduler is not None:
            return f"the Dask scheduler at {self.scheduler}"
        return f"a local Dask cluster of {self.workers} worker {self.kind.value}"


@dataclass(frozen=True)
class ChunkStarted:
    """A worker reported that it began a chunk (its process id: where it runs)."""

    chunk: Chunk
    worker: str
    pid: int


@dataclass(frozen=True)
class ChunkWritten:
    """A chunk's result arrived and is on disk."""

    chunk: Chunk
    path: Path
    rows: int
    done: int
    total: int


SweepEvent = ChunkStarted | ChunkWritten


@contextmanager
def open_client(options: ClusterOptions) -> Iterator:
    """A ``distributed.Client`` on the cluster of ``options`` (a local one is started, and closed
    with its workers on exit). A scheduler that does not answer within the timeout, or a local
    cluster that does not start, raises :class:`SweepClusterError` naming the option."""
    import dask
    from distributed import Client, LocalCluster

    timeout = f"{options.connect_timeout_s}s"
    with dask.config.set({"distributed.comm.timeouts.connect": timeout}):
        if options.scheduler is not None:
            probe_scheduler(options.scheduler, options.connect_timeout_s)  # bounded: connect and handshake
            try:
                client = Client(options.scheduler, timeout=timeout, set_as_default=False)
            except Exception as exc:  # noqa: BLE001 - whatever Dask raises, one line naming the option
                raise SweepClusterError(
                    f"--scheduler: expected a reachable Dask scheduler at tcp://HOST:PORT, got no answer from "
                    f"{options.scheduler} within {options.connect_timeout_s:g} s "
                    f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
            with client:
                yield client
            return
        processes = options.kind is WorkerKind.PROCESSES
        try:
            # no dashboard (it would need bokeh); the scheduler's plain HTTP routes on a free loopback port
            # (worker processes talk over loopback TCP, threads in-process: no host then)
            cluster = LocalCluster(n_workers=options.workers, threads_per_worker=1, processes=processes,
                                   dashboard_address=None, **({"host": "127.0.0.1"} if processes else {}),
                                   scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
        except (OSError, TimeoutError, RuntimeError) as exc:
            raise SweepClusterError(f"--workers: expected a local Dask cluster of {options.workers} workers to "
                                    f"start, got {type(exc).__name__}: {exc}") from None
        with cluster, Client(cluster, set_as_default=False) as client:
            yield client


def chunk_task(spec: SweepSpec, chunk: Chunk, kernel_threads: int | None):
    """What a worker runs for one chunk: report the start (:data:`STARTED_TOPIC`), then
    :func:`exo_study.sweep.run_chunk`. Returns the chunk's pyarrow Table."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except ValueError:  # not inside a worker (called directly)
        worker = None
    if worker is not None:
        worker.log_event(STARTED_TOPIC, {"point": chunk.point, "start": chunk.start, "stop": chunk.stop,
                                         "worker": worker.address, "pid": os.getpid()})
    if kernel_threads is not None:
        from exo_sim.fast import threads
        import numba

        threads(min(kernel_threads, numba.config.NUMBA_NUM_THREADS))
    return run_chunk(spec, chunk)


def run_sweep_dask(spec: SweepSpec, out: Path, client, chunk_trials: int = DEFAULT_CHUNK_TRIALS,
                   figures: bool = True, kernel_threads: int | None = 1,
                   on_event: Callable[[SweepEvent], None] | None = None) -> SweepRun:
    """Run the chunks of ``spec`` not yet in ``out`` on ``client``'s cluster, write each as it
    arrives, then the table, the summary and the figures (:func:`exo_study.sweep.finish_sweep`).

    Parameters
    ----------
    spec : SweepSpec
    out : Path
        The sweep's folder (a new one, or one holding this very sweep: it resumes).
    client : distributed.Client
        From :func:`open_client`.
    chunk_trials : int
        Trials per chunk (of every condition and law of a point).
    figures : bool
    kernel_threads : int or None
        Threads of the compiled kernel inside each task (None: numba's default).
    on_event : callable(SweepEvent), optional
        Told of every :class:`ChunkStarted` (from the client's event-loop thread) and
        :class:`ChunkWritten` (from the calling thread).
    """
    from distributed import as_completed

    out = prepare_out(spec, out)
    plan = chunk_plan(spec, out, chunk_trials)
    todo = [c for p in spec.points for c in plan[p.index]]
    pending_points = {c.point for c in todo}
    resumed_chunks = sum(len(v) for v in existing_chunks(spec, out).values())
    (out / CHUNKS_DIR).mkdir(exist_ok=True)
    if on_event is not None:
        def started(event) -> None:
            msg = event[1]
            on_event(ChunkStarted(Chunk(msg["point"], msg["start"], msg["stop"]), msg["worker"], msg["pid"]))

        client.subscribe_topic(STARTED_TOPIC, started)
    try:
        futures = [client.submit(chunk_task, spec, c, kernel_threads, pure=False,
                                 key=f"exo-chunk-{spec.digest}-{c.point}-{c.start}-{c.stop}")
                   for c in todo]
        by_key = {f.key: c for f, c in zip(futures, todo)}
        for k, fut in enumerate(as_completed(futures, loop=client.loop), 1):
            chunk = by_key[fut.key]
            try:
                table = fut.result()
            except ExoError:
                raise
            except Exception as exc:  # KilledWorker and what a worker raised, named by chunk
                raise SweepClusterError(f"{spec.path}: {chunk.label}: expected a result from the cluster, got "
                                        f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") \
                    from None
            path = write_table_atomic(table, out / CHUNKS_DIR / chunk.file_name)
            fut.release()
            if on_event is not None:
                on_event(ChunkWritten(chunk, path, table.num_rows, k, len(todo)))
    finally:
        if on_event is not None:
            client.unsubscribe_topic(STARTED_TOPIC)
    rows, files = finish_sweep(spec, out, figures)
    return SweepRun(len(spec.points), len(spec.points) - len(pending_points), len(pending_points), rows, files,
                    chunks_resumed=resumed_chunks, chunks_ran=len(todo))

