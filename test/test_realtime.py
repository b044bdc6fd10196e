"""exo_ros_common.realtime: each measure's typed outcome (applied, off, not permitted, not
available) with fake OS calls, the GC guard's timing, once per process; and the real calls in a
child process (the pytest process itself is never made real-time)."""

from __future__ import annotations

import errno
import gc
import json
import os
import subprocess
import sys

import pytest

from exo_ros_common import realtime as rt
from exo_ros_common.realtime import GcGuard, GcMode, Measure, Outcome, RealtimeSettings, System


def _eperm(*_a):
    raise PermissionError(errno.EPERM, "Operation not permitted")


def _calls():
    log = []
    return log, System(setaffinity=lambda tid, cpus: log.append(("aff", tid, tuple(sorted(cpus)))),
                       getaffinity=lambda _pid: {0, 1, 2, 3},
                       setscheduler=lambda tid, pol, prm: log.append(("fifo", tid, prm.sched_priority)),
                       fifo=1, mlockall=lambda flags: log.append(("mlock", flags)) or 0,
                       threads=lambda: [11, 12, 13], dds_threads=lambda: [21, 22],
                       cpu_latency_path=os.devnull)


def _measures(settings, system):
    report, guard = rt.apply(settings, system)
    guard.stop()
    rt.release_cpu_latency()
    return report


def test_every_measure_applied_to_every_thread():
    log, system = _calls()
    report = _measures(RealtimeSettings(cpus=(-1,), fifo_priority=42, mlockall=True, gc=GcMode.FREEZE), system)
    assert [r.outcome for r in report.results] == [Outcome.APPLIED] * 5
    assert ("mlock", rt.MCL_CURRENT | rt.MCL_FUTURE) in log
    # the loop's threads pinned (-1: the last allowed CPU), and the DDS threads with them
    assert [c for c in log if c[0] == "aff"] == [("aff", t, (3,)) for t in (11, 12, 13, 21, 22)]
    # the DDS threads one priority below the loop: it preempts them, they preempt the rest
    assert [c for c in log if c[0] == "fifo"] == [("fifo", t, 42) for t in (11, 12, 13)] + [("fifo", t, 41) for t in (21, 22)]
    assert report.message() is None
    assert report.to_dict()["sched_fifo"] == {"outcome": "applied", "detail": "priority 42 (DDS threads 41)"}
    assert rt.dds_priority(1) == 1 and rt.dds_priority(99) == 98


def test_dds_affinity_off_leaves_the_dds_threads_unpinned():
    """exo-bringup's composed process: nothing of its loop crosses DDS, its DDS threads stay free."""
    log, system = _calls()
    report = _measures(RealtimeSettings(cpus=(0,), dds_affinity=False, gc=GcMode.DEFAULT), system)
    assert [c for c in log if c[0] == "aff"] == [("aff", t, (0,)) for t in (11, 12, 13)]
    assert report.to_dict()["affinity"]["detail"] == "CPUs [0] of [0, 1, 2, 3]"
    assert RealtimeSettings.from_parameters({"rt_cpus": [-1], "rt_fifo_priority": 50, "rt_mlockall": True,
                                             "rt_gc": "default", "rt_dds_affinity": False}).dds_affinity is False


def test_not_permitted_is_one_line_and_never_raises():
    _, system = _calls()
    system.setscheduler = _eperm
    system.setaffinity = _eperm
    system.mlockall = _eperm
    report = _measures(RealtimeSettings(gc=GcMode.DEFAULT), system)
    assert report.outcome(Measure.FIFO) is Outcome.NOT_PERMITTED
    assert report.outcome(Measure.AFFINITY) is Outcome.NOT_PERMITTED
    assert report.outcome(Measure.MLOCKALL) is Outcome.NOT_PERMITTED
    assert report.outcome(Measure.GC) is Outcome.OFF
    msg = report.message()
    assert msg is not None and "\n" not in msg and msg.count(" not permitted (") == 3
    assert "limits.conf" in msg  # how to permit them, on the same line


def test_not_available_and_off():
    system = System(setaffinity=None, getaffinity=None, setscheduler=None, fifo=None,
                    mlockall=lambda f: (_ for _ in ()).throw(OSError(errno.ENOSYS, "Function not implemented")),
                    threads=lambda: [1], dds_threads=lambda: [], cpu_latency_path="/nonexistent/cpu_dma_latency")
    report = _measures(RealtimeSettings(), system)
    assert [r.outcome for r in report.results[:4]] == [Outcome.NOT_AVAILABLE] * 4
    assert "limits.conf" not in report.message()  # no permission would make them available
    off = _measures(rt.off(), _calls()[1])
    assert [r.outcome for r in off.results] == [Outcome.OFF] * 5 and off.message() is None


def test_cpu_latency_request_is_written_held_and_released(tmp_path):
    """The PM QoS request: a 0 (int32) written to the device and the file kept open until
    release; EACCES (an unprivileged user) is not permitted, one line."""
    import struct

    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    _, system = _calls()
    system.cpu_latency_path = str(dev)
    report, guard = rt.apply(RealtimeSettings(cpus=(), fifo_priority=0, mlockall=False, gc=GcMode.DEFAULT), system)
    try:
        assert report.outcome(Measure.CPU_LATENCY) is Outcome.APPLIED
        assert dev.read_bytes() == struct.pack("i", 0) and len(rt._LATENCY_FD) == 1
        fd = rt._LATENCY_FD[0]
        os.fstat(fd)  # open while the run goes
    finally:
        guard.stop()
        rt.release_cpu_latency()
    assert not rt._LATENCY_FD
    with pytest.raises(OSError):
        os.fstat(fd)
    dev.chmod(0o400)
    if os.geteuid() != 0:  # root ignores the file mode
        denied = _measures(RealtimeSettings(cpus=(), fifo_priority=0, mlockall=False, gc=GcMode.DEFAULT), system)
        assert denied.outcome(Measure.CPU_LATENCY) is Outcome.NOT_PERMITTED


def test_a_cpu_index_beyond_the_allowed_ones_is_not_available():
    _, system = _calls()
    report = _measures(RealtimeSettings(cpus=(7,), fifo_priority=0, mlockall=False, gc=GcMode.DEFAULT), system)
    assert report.outcome(Measure.AFFINITY) is Outcome.NOT_AVAILABLE
    assert "rt_cpus [7]" in report.message()


@pytest.mark.parametrize("kwargs, field", [({"fifo_priority": 100}, "rt_fifo_priority"),
                                           ({"fifo_priority": -1}, "rt_fifo_priority"),
                                           ({"cpus": (1.5,)}, "rt_cpus")])
def test_bad_settings_name_the_parameter(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RealtimeSettings(**kwargs)


def test_parameters_table_defaults_are_valid():
    specs = {s.name: s for s in rt.parameter_specs(True)}
    values = {n: s.default for n, s in specs.items()}
    assert all(s.validate(s.default) is None for s in specs.values())
    assert rt.settings_of(values) == RealtimeSettings()
    assert rt.settings_of({**values, "rt_measures": False}) is None
    assert rt.settings_of({**values, "rt_affinity": False}).cpus == ()
    assert specs["rt_gc"].validate("never") is not None
    assert specs["rt_cpus"].validate([0, True]) is not None


def test_gc_guard_disables_counts_and_restores():
    was = gc.isenabled()
    guard = GcGuard(GcMode.FREEZE_DISABLE)
    try:
        result = guard.start()
        assert result.outcome is Outcome.APPLIED and not gc.isenabled()
        assert gc.get_freeze_count() > 0
        gc.collect()  # an explicit collection is still timed
        st = guard.stats()
        assert st["collections"] == 1 and st["pause_ms_max"] > 0 and st["mode"] == "freeze_disable"
    finally:
        guard.stop()
        gc.unfreeze()
    assert gc.isenabled() == was


def test_gc_default_mode_leaves_collection_on():
    guard = GcGuard(GcMode.DEFAULT)
    try:
        assert guard.start().outcome is Outcome.OFF and gc.isenabled()
        cycles = []
        for _ in range(20000):  # reference cycles: automatic collections happen and are timed
            a = []
            a.append(a)
            cycles.append(None)
        assert guard.stats()["collections"] > 0
    finally:
        guard.stop()


_CHILD = r"""
import json, os
from exo_ros_common import realtime as rt
report, guard = rt.apply_once(rt.RealtimeSettings(cpus=(0,), fifo_priority=10, mlockall=True), "a")
again, _ = rt.apply_once(rt.RealtimeSettings(), "b")
out = {"report": report.to_dict(), "same": again is report, "policy": os.sched_getscheduler(0),
       "fifo": os.SCHED_FIFO, "cpus": sorted(os.sched_getaffinity(0)), "first": sorted(os.sched_getaffinity(0))}
rt.release("a"); rt.release("b")
print(json.dumps(out))
"""


def test_real_calls_in_a_child_process():
    """The real OS calls: applied where this user may (root here), else not permitted; never an
    exception. Once per process: the second node gets the first's report."""
    out = json.loads(subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, check=True,
                                    timeout=60).stdout)
    assert out["same"]
    fifo = out["report"]["sched_fifo"]["outcome"]
    assert fifo in ("applied", "not_permitted")
    if fifo == "applied":
        assert out["policy"] == out["fifo"]
    assert out["report"]["affinity"]["outcome"] == "applied"
    assert out["cpus"] == [min(os.sched_getaffinity(0))]
    assert out["report"]["mlockall"]["outcome"] in ("applied", "not_permitted")


def test_steal_share_from_proc_stat(tmp_path):
    """The hypervisor's share of the CPU time between two /proc/stat readings (user nice system
    idle iowait irq softirq steal guest guest_nice, ticks); None where the file is unusable."""
    from exo_ros_common.realtime import CpuTimes, steal_share

    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("cpu  100 0 50 800 10 0 5 35 7 0\ncpu0 1 2 3\n")
    b.write_text("cpu  160 0 70 860 10 0 5 95 9 0\n")
    before, after = CpuTimes.now(str(a)), CpuTimes.now(str(b))
    assert before == CpuTimes(1000, 35) and after == CpuTimes(1200, 95)
    assert steal_share(before, after) == pytest.approx(60 / 200)
    assert steal_share(after, before) is None and steal_share(None, after) is None
    (tmp_path / "bad").write_text("intr 1 2 3\n")
    assert CpuTimes.now(str(tmp_path / "bad")) is None and CpuTimes.now(str(tmp_path / "none")) is None
    here = CpuTimes.now()                            # this machine (Linux): a reading
    assert here is None or (here.total > 0 and 0 <= here.steal <= here.total)
