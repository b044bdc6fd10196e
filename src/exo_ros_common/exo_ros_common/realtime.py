"""Real-time measures of a node process (ROS-free): CPU pinning, SCHED_FIFO, mlockall, the GC.

What real-time ROS 2 practice does for a control loop (ros2 ``realtime_support``, the
``pendulum_control`` demo's ``rttest``): lock the process's memory (no page fault in the loop),
run its threads under a real-time scheduling policy (the loop preempts ordinary processes), pin
them to a CPU (no migration, warm caches), and keep the garbage collector out of the loop. Each
is a separate measure here, each can be switched off (an ablation measures them one by one), and
each has a typed outcome: applied, off, not permitted (EPERM: an unprivileged user, the usual case
on a desktop), not available (the OS or the Python build lacks it). A measure that cannot apply
never fails the run: :meth:`RealtimeReport.message` is the one line that says what did not apply.

The process measures act on the main thread (pinned, at ``rt_fifo_priority``) and on the DDS
middleware's threads that exist when they are applied (``/proc/self/task``; :func:`_dds_threads`
says why not the others): those one priority below the loop (:func:`dds_priority`) and never
pinned, so the loop preempts them and they can run on another CPU meanwhile. Threads the main
thread creates later inherit its policy and affinity. They are applied once per process
(:func:`apply_once`): the nodes of a composed process share them.

The GC (:class:`GcGuard`): ``freeze`` moves every object of the start-up into the permanent
generation (a collection never scans them again); ``freeze_disable`` also disables automatic
collection for the run (the nodes' hot paths make no reference cycles worth collecting: the
objects left uncollected are counted at the end, :meth:`GcGuard.stats`), and collects once at the
end (a safe point). Every collection during the run is timed (``gc.callbacks``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import enum
import errno
import gc
import os
import struct
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

#: mlockall flags (Linux, <sys/mman.h>): lock what is mapped now and what will be.
MCL_CURRENT, MCL_FUTURE = 1, 2


class Measure(enum.Enum):
    """The process measures, in the order they are applied."""

    MLOCKALL = "mlockall"
    AFFINITY = "affinity"
    FIFO = "sched_fifo"
    CPU_LATENCY = "cpu_dma_latency"
    GC = "gc"


class Outcome(enum.Enum):
    """What became of one measure."""

    APPLIED = "applied"
    OFF = "off"                      # switched off by its parameter
    NOT_PERMITTED = "not_permitted"  # EPERM / EACCES (an unprivileged user)
    NOT_AVAILABLE = "not_available"  # the OS or this Python lacks it, or an invalid request


class GcMode(enum.Enum):
    """How the garbage collector runs during a real-time run."""

    FREEZE_DISABLE = "freeze_disable"  # start-up frozen, no automatic collection in the run
    FREEZE = "freeze"                  # start-up frozen, automatic collection as usual
    DEFAULT = "default"                # Python's own behaviour (the ablation's reference)


@dataclass(frozen=True)
class MeasureResult:
    """One measure's outcome; ``detail`` says what was applied or why not (for people: no
    behaviour depends on its wording, only on ``outcome``)."""

    measure: Measure
    outcome: Outcome
    detail: str = ""

    def to_dict(self) -> dict[str, str]:
        return {"outcome": self.outcome.value, "detail": self.detail}


@dataclass(frozen=True)
class RealtimeSettings:
    """Which measures to apply.

    Attributes
    ----------
    cpus : tuple of int
        CPUs to pin the process's threads to, by index into the CPUs this process may use (its
        affinity at start): ``-1`` is the last one (Python's indexing); empty: no pinning.
    fifo_priority : int
        SCHED_FIFO priority, 1-99; 0: no real-time policy.
    mlockall : bool
        Lock the process's memory (current and future pages).
    cpu_latency : bool
        Hold a 0 us PM QoS request on ``/dev/cpu_dma_latency`` while the process runs (what
        ``cyclictest`` does): no CPU enters an idle state that takes time to leave. On a VM
        the vCPUs then poll instead of halting, so the host does not have to wake a halted vCPU
        for each period.
    gc : GcMode
    dds_affinity : bool
        Pin the DDS threads (one priority below the loop) to ``cpus`` as well. Where the loop's
        messages cross processes (the four-process graph) its every period then depends on one
        CPU only. Free to run on the other CPU, they were the likely cause of safe-torque periods
        with no late one (the state or the command undelivered while the plant ran on time, as a
        stall of that CPU would do); pinned, fewer late periods and a tenth of the run-queue wait
        were measured (docs/realtime.md, fifth session). Where nothing of the loop
        crosses DDS (the composed process), they are better left on the other CPU, beside it.
    """

    cpus: tuple[int, ...] = (-1,)
    fifo_priority: int = 50
    mlockall: bool = True
    gc: GcMode = GcMode.FREEZE_DISABLE
    cpu_latency: bool = True
    dds_affinity: bool = True

    def __post_init__(self) -> None:
        if not all(isinstance(c, int) and not isinstance(c, bool) for c in self.cpus):
            raise ValueError(f"rt_cpus: expected a list of CPU indices (integers), got {list(self.cpus)!r}")
        if not (isinstance(self.fifo_priority, int) and 0 <= self.fifo_priority <= 99):
            raise ValueError(f"rt_fifo_priority: expected an integer 0-99 (0: none), got {self.fifo_priority!r}")

    @classmethod
    def from_parameters(cls, p: Mapping[str, Any]) -> "RealtimeSettings":
        """From a node's ``rt_*`` parameters (:data:`PARAMETER_SPECS`)."""
        cpus = tuple(int(c) for c in p["rt_cpus"]) if p.get("rt_affinity", True) else ()
        return cls(cpus=cpus, fifo_priority=int(p["rt_fifo_priority"]),
                   mlockall=bool(p["rt_mlockall"]), gc=GcMode(p["rt_gc"]),
                   cpu_latency=bool(p.get("rt_cpu_latency", True)),
                   dds_affinity=bool(p.get("rt_dds_affinity", True)))


@dataclass(frozen=True)
class RealtimeReport:
    """The outcome of every measure (what a run was recorded under)."""

    results: tuple[MeasureResult, ...]

    def outcome(self, measure: Measure) -> Outcome:
        return next(r.outcome for r in self.results if r.measure is measure)

    def to_dict(self) -> dict[str, dict[str, str]]:
        return {r.measure.value: r.to_dict() for r in self.results}

    def message(self) -> str | None:
        """One line naming the measures that were asked for and did not apply (None: all did)."""
        missing = [f"{r.measure.value} {r.outcome.value.replace('_', ' ')} ({r.detail})" for r in self.results
                   if r.outcome in (Outcome.NOT_PERMITTED, Outcome.NOT_AVAILABLE)]
        if not missing:
            return None
        hint = ("; to permit them: limits.conf rtprio and memlock for the user, or CAP_SYS_NICE and "
                "CAP_IPC_LOCK (README, 'Real time that holds its rate')"
                if any(r.outcome is Outcome.NOT_PERMITTED for r in self.results) else "")
        return "real-time measures not applied: " + "; ".join(missing) + hint


def _denied(exc: OSError) -> bool:
    return exc.errno in (errno.EPERM, errno.EACCES)


def _task_comms() -> list[tuple[int, str]] | None:
    """(thread id, name) of this process's threads (``/proc/self/task``); None where it is missing."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return None
    out = []
    for tid in sorted(tids):
        try:
            out.append((tid, open(f"/proc/self/task/{tid}/comm").read().strip()))
        except OSError:
            continue
    return out


def _main_thread() -> list[int]:
    """The thread the loop runs in: the main thread (every node callback runs there; threads it
    creates later inherit its policy and affinity). The calling thread where /proc is missing."""
    return [os.getpid()] if _task_comms() is not None else [0]


def _dds_threads() -> list[int]:
    """The DDS middleware's threads (``dds.*``: receive, events, watchdog) that exist now.

    Not the other native threads: a multi-threaded BLAS's workers spin while they wait for work,
    and under SCHED_FIFO on the pinned CPU they starved the main thread for minutes (measured: a
    start-up ``lstsq``); nor the Python worker threads a node started (a start-up computation in
    a pool must not hold the real-time CPU)."""
    comms = _task_comms() or []
    return [tid for tid, comm in comms if comm.startswith("dds.") and tid != os.getpid()]


def dds_priority(fifo_priority: int) -> int:
    """The SCHED_FIFO priority of the DDS threads for a loop at ``fifo_priority``: one below it
    (at least 1). At the loop's own priority, a DDS thread busy for a while (discovery, a burst of
    messages) would hold the loop's CPU until it blocked, as SCHED_FIFO does not share a CPU
    between equal priorities; one below, the loop preempts it and it still preempts every
    ordinary process."""
    return max(1, int(fifo_priority) - 1)


@dataclass
class System:
    """The OS calls the measures use (tests give fakes: EPERM, missing calls)."""

    setaffinity: Callable[[int, set], None] | None = getattr(os, "sched_setaffinity", None)
    getaffinity: Callable[[int], set] | None = getattr(os, "sched_getaffinity", None)
    setscheduler: Callable[..., None] | None = getattr(os, "sched_setscheduler", None)
    fifo: int | None = getattr(os, "SCHED_FIFO", None)
    mlockall: Callable[[int], int] | None = None   # returns 0 or -1 with errno (libc); None: look it up
    cpu_latency_path: str = "/dev/cpu_dma_latency"  # the PM QoS device (tests: a file of their own)
    threads: Callable[[], list[int]] = _main_thread      # the loop's: pinned, at rt_fifo_priority
    dds_threads: Callable[[], list[int]] = _dds_threads  # at dds_priority(); pinned with dds_affinity

    def libc_mlockall(self) -> Callable[[int], int] | None:
        if self.mlockall is not None:
            return self.mlockall
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
            fn = libc.mlockall
        except (OSError, AttributeError):
            return None

        def call(flags: int) -> int:
            r = fn(flags)
            if r != 0:
                e = ctypes.get_errno()
                raise OSError(e, os.strerror(e))
            return r

        return call


def _mlockall(s: RealtimeSettings, sys_: System) -> MeasureResult:
    if not s.mlockall:
        return MeasureResult(Measure.MLOCKALL, Outcome.OFF)
    call = sys_.libc_mlockall()
    if call is None:
        return MeasureResult(Measure.MLOCKALL, Outcome.NOT_AVAILABLE, "no mlockall in this C library")
    try:
        call(MCL_CURRENT | MCL_FUTURE)
    except OSError as exc:
        outcome = Outcome.NOT_PERMITTED if _denied(exc) or exc.errno == errno.ENOMEM else Outcome.NOT_AVAILABLE
        return MeasureResult(Measure.MLOCKALL, outcome, f"errno {errno.errorcode.get(exc.errno, exc.errno)}: "
                                                         f"{exc.strerror}")
    return MeasureResult(Measure.MLOCKALL, Outcome.APPLIED, "MCL_CURRENT | MCL_FUTURE")


def _affinity(s: RealtimeSettings, sys_: System) -> MeasureResult:
    if not s.cpus:
        return MeasureResult(Measure.AFFINITY, Outcome.OFF)
    if sys_.setaffinity is None or sys_.getaffinity is None:
        return MeasureResult(Measure.AFFINITY, Outcome.NOT_AVAILABLE, "no sched_setaffinity on this OS")
    allowed = sorted(sys_.getaffinity(0))
    try:
        cpus = {allowed[i] for i in s.cpus}
    except IndexError:
        return MeasureResult(Measure.AFFINITY, Outcome.NOT_AVAILABLE,
                             f"rt_cpus {list(s.cpus)}: this process may use {len(allowed)} CPU(s) {allowed}")
    try:
        for tid in [*sys_.threads(), *(sys_.dds_threads() if s.dds_affinity else ())]:
            try:
                sys_.setaffinity(tid, cpus)
            except ProcessLookupError:
                continue  # a thread that ended meanwhile
    except OSError as exc:
        outcome = Outcome.NOT_PERMITTED if _denied(exc) else Outcome.NOT_AVAILABLE
        return MeasureResult(Measure.AFFINITY, outcome, f"errno {errno.errorcode.get(exc.errno, exc.errno)}: "
                                                        f"{exc.strerror}")
    return MeasureResult(Measure.AFFINITY, Outcome.APPLIED, f"CPUs {sorted(cpus)} of {allowed}"
                                                            + (", DDS threads too" if s.dds_affinity else ""))


def _fifo(s: RealtimeSettings, sys_: System) -> MeasureResult:
    if s.fifo_priority <= 0:
        return MeasureResult(Measure.FIFO, Outcome.OFF)
    if sys_.setscheduler is None or sys_.fifo is None:
        return MeasureResult(Measure.FIFO, Outcome.NOT_AVAILABLE, "no sched_setscheduler / SCHED_FIFO on this OS")
    dds = dds_priority(s.fifo_priority)
    try:
        for tids, prio in ((sys_.threads(), s.fifo_priority), (sys_.dds_threads(), dds)):
            for tid in tids:
                try:
                    sys_.setscheduler(tid, sys_.fifo, os.sched_param(prio))
                except ProcessLookupError:
                    continue  # a thread that ended meanwhile
    except OSError as exc:
        outcome = Outcome.NOT_PERMITTED if _denied(exc) else Outcome.NOT_AVAILABLE
        return MeasureResult(Measure.FIFO, outcome, f"errno {errno.errorcode.get(exc.errno, exc.errno)}: "
                                                    f"{exc.strerror}")
    return MeasureResult(Measure.FIFO, Outcome.APPLIED, f"priority {s.fifo_priority} (DDS threads {dds})")


#: The PM QoS request this process holds open (its file descriptor), if any.
_LATENCY_FD: list[int] = []


def _cpu_latency(s: RealtimeSettings, sys_: System) -> MeasureResult:
    """Hold a 0 us request on ``sys_.cpu_latency_path``: the kernel keeps it while the file is
    open (:func:`release_cpu_latency` closes it; so does the process's exit)."""
    if not s.cpu_latency:
        return MeasureResult(Measure.CPU_LATENCY, Outcome.OFF)
    if _LATENCY_FD:
        return MeasureResult(Measure.CPU_LATENCY, Outcome.APPLIED, "0 us (held already)")
    try:
        fd = os.open(sys_.cpu_latency_path, os.O_WRONLY)
    except FileNotFoundError:
        return MeasureResult(Measure.CPU_LATENCY, Outcome.NOT_AVAILABLE, f"no {sys_.cpu_latency_path} (PM QoS)")
    except OSError as exc:
        outcome = Outcome.NOT_PERMITTED if _denied(exc) else Outcome.NOT_AVAILABLE
        return MeasureResult(Measure.CPU_LATENCY, outcome, f"errno {errno.errorcode.get(exc.errno, exc.errno)}: "
                                                           f"{exc.strerror}")
    try:
        os.write(fd, struct.pack("i", 0))
    except OSError as exc:
        os.close(fd)
        return MeasureResult(Measure.CPU_LATENCY, Outcome.NOT_AVAILABLE,
                             f"errno {errno.errorcode.get(exc.errno, exc.errno)}: {exc.strerror}")
    _LATENCY_FD.append(fd)
    return MeasureResult(Measure.CPU_LATENCY, Outcome.APPLIED, "0 us, held while the process runs")


def release_cpu_latency() -> None:
    """Close the PM QoS request (the CPUs may idle deeply again)."""
    while _LATENCY_FD:
        try:
            os.close(_LATENCY_FD.pop())
        except OSError:
            pass


class GcGuard:
    """The garbage collector during a run: frozen start-up, collection off or on, every pause timed."""

    def __init__(self, mode: GcMode):
        self.mode = mode
        self.collections = 0
        self.pause_s_total = 0.0
        self.pause_s_max = 0.0
        self._t0: float | None = None
        self.frozen = 0
        self.active = False

    def _callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        elif self._t0 is not None:
            d = time.perf_counter() - self._t0
            self._t0 = None
            self.collections += 1
            self.pause_s_total += d
            self.pause_s_max = max(self.pause_s_max, d)

    def start(self) -> MeasureResult:
        """At the run's start (after start-up): freeze and disable as the mode says; from now on
        every collection is timed."""
        if not self.active:
            self.active = True
            if self.mode is not GcMode.DEFAULT:
                gc.collect()
                gc.freeze()
                self.frozen = gc.get_freeze_count()
            if self.mode is GcMode.FREEZE_DISABLE:
                gc.disable()
            gc.callbacks.append(self._callback)  # the run's collections from here on
        if self.mode is GcMode.DEFAULT:
            return MeasureResult(Measure.GC, Outcome.OFF, "automatic collection")
        what = "frozen" + (", no collection in the run" if self.mode is GcMode.FREEZE_DISABLE else "")
        return MeasureResult(Measure.GC, Outcome.APPLIED, f"{self.frozen} start-up objects {what}")

    def stats(self) -> dict[str, Any]:
        """What the GC did since :meth:`start` (for the ``finished`` event)."""
        return {"mode": self.mode.value, "collections": self.collections,
                "pause_ms_max": self.pause_s_max * 1e3, "pause_ms_total": self.pause_s_total * 1e3,
                "uncollected_objects": sum(gc.get_count())}

    def stop(self) -> None:
        """At the run's end (a safe point): collection back on, and one collection."""
        if not self.active:
            return
        self.active = False
        if self.mode is GcMode.FREEZE_DISABLE:
            gc.enable()
        try:
            gc.callbacks.remove(self._callback)
        except ValueError:
            pass


@dataclass
class _Applied:
    settings: RealtimeSettings
    report: RealtimeReport
    gc: GcGuard
    users: list = field(default_factory=list)


_PROCESS: _Applied | None = None


def apply(settings: RealtimeSettings, system: System | None = None) -> tuple[RealtimeReport, GcGuard]:
    """Apply every measure of ``settings`` to this process now; (the report, the GC guard)."""
    sys_ = system or System()
    results = [_mlockall(settings, sys_), _affinity(settings, sys_), _fifo(settings, sys_),
               _cpu_latency(settings, sys_)]
    guard = GcGuard(settings.gc)
    results.append(guard.start())
    return RealtimeReport(tuple(results)), guard


def apply_once(settings: RealtimeSettings, user: str = "") -> tuple[RealtimeReport, GcGuard]:
    """:func:`apply`, once per process (the nodes of a composed process share the measures: the
    first node's settings hold; a later node's differing settings are said in the report)."""
    global _PROCESS
    if _PROCESS is None:
        report, guard = apply(settings)
        _PROCESS = _Applied(settings, report, guard)
    _PROCESS.users.append(user)
    return _PROCESS.report, _PROCESS.gc


def release(user: str = "") -> None:
    """A node's run ended: once every node that applied the measures has, the GC runs again."""
    if _PROCESS is None:
        return
    if user in _PROCESS.users:
        _PROCESS.users.remove(user)
    if not _PROCESS.users:
        _PROCESS.gc.stop()
        release_cpu_latency()


def parameter_specs(on_by_default: bool = True, fifo_priority: int = 50):
    """The ``rt_*`` parameters of a node (:class:`exo_ros_common.params.ParamSpec` entries);
    ``fifo_priority``: the default of ``rt_fifo_priority``."""
    from .params import ParamSpec, integer, one_of

    def cpus_check(v):
        from .params import as_list

        v = as_list(v)
        if isinstance(v, list) and all(isinstance(c, int) and not isinstance(c, bool) for c in v):
            return None
        return f"expected a list of CPU indices (integers; -1 the last CPU; [] no pinning), got {v!r}"

    return (
        ParamSpec("rt_measures", bool(on_by_default), "real time: apply the process measures below "
                  "(exo_ros_common.realtime); false: none of them", read_only=True),
        ParamSpec("rt_affinity", True, "real time: pin the process's threads to rt_cpus (false: no pinning; "
                  "an empty list cannot be written in a ROS parameter file)", read_only=True),
        ParamSpec("rt_cpus", [-1], "real time: the CPUs to pin to (indices into the CPUs the process may use, "
                  "-1 the last)", cpus_check, read_only=True),
        ParamSpec("rt_fifo_priority", int(fifo_priority), "real time: SCHED_FIFO priority of the process's threads (1-99; 0 none)",
                  integer(lo=0, hi=99), read_only=True),
        ParamSpec("rt_mlockall", True, "real time: lock the process's memory (mlockall)", read_only=True),
        ParamSpec("rt_dds_affinity", True, "real time: pin the DDS threads to rt_cpus too (one priority below "
                  "the loop); exo-bringup's composed process: false (nothing of its loop crosses DDS)",
                  read_only=True),
        ParamSpec("rt_cpu_latency", True, "real time: hold a 0 us request on /dev/cpu_dma_latency (no deep CPU "
                  "idle state; on a VM no halted vCPU to wake)", read_only=True),
        ParamSpec("rt_gc", GcMode.FREEZE_DISABLE.value, "real time: garbage collector during the run: "
                  "freeze_disable | freeze | default", one_of(*(m.value for m in GcMode)), read_only=True),
    )


def off() -> RealtimeSettings:
    """Every measure off (the ablation's reference)."""
    return RealtimeSettings(cpus=(), fifo_priority=0, mlockall=False, gc=GcMode.DEFAULT, cpu_latency=False)


def settings_of(p: Mapping[str, Any]) -> RealtimeSettings | None:
    """A node's settings from its parameters; None when ``rt_measures`` is false."""
    return RealtimeSettings.from_parameters(p) if p.get("rt_measures") else None


__all__: Sequence[str] = ("GcGuard", "GcMode", "Measure", "MeasureResult", "Outcome", "RealtimeReport",
                          "RealtimeSettings", "System", "apply", "apply_once", "off", "parameter_specs",
                          "release", "release_cpu_latency", "settings_of")


# --------------------------------------------------------------------------- the host
@dataclass(frozen=True)
class CpuTimes:
    """The machine's CPU time since boot, from the first line of ``/proc/stat``, in clock ticks:
    ``total`` (user .. steal; guest time is already inside user and nice) and ``steal`` (time the
    hypervisor ran something else while this VM wanted to run).

    Why: on a virtual machine a busy host stalls the VM whatever the process measures do, and a
    real-time run's late periods then say nothing about the loop; the share of steal over the run
    (:func:`steal_share`) says whether that happened."""

    total: int
    steal: int

    @classmethod
    def now(cls, path: str = "/proc/stat") -> "CpuTimes | None":
        """The current times, or None where ``path`` is missing or not in the Linux format."""
        try:
            with open(path) as f:
                fields = f.readline().split()
            ticks = [int(x) for x in fields[1:9]]
        except (OSError, ValueError):
            return None
        if not fields or fields[0] != "cpu" or len(ticks) < 8:
            return None
        return cls(sum(ticks), ticks[7])


def steal_share(before: CpuTimes | None, after: CpuTimes | None) -> float | None:
    """The share (0-1) of the machine's CPU time between two readings that was stolen by the
    hypervisor; None when either reading is missing or no time passed."""
    if before is None or after is None or after.total <= before.total:
        return None
    return (after.steal - before.steal) / (after.total - before.total)
