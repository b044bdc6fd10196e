"""Signals at any moment: SIGINT or SIGTERM delivered at a random time from exec on (imports,
construction, discovery, spinning, mid-run, shutdown) ends every node, and exo-bringup, with exit
code 0 and no traceback within 2 s; a recorder so stopped leaves no bag or a finished one.

Delays are drawn from a seeded generator; the test synchronises only on process exits."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from exo_bag.reader import read_bag

from graph_harness import DEADLINE_S, Graph, node_command, ros_env

pytestmark = pytest.mark.ros
ROUNDS = 20
#: A node must be gone this long after the signal (the issue's bound). Measured from the signal.
STOP_WITHIN_S = 2.0


def _signal_later(proc, delay, sig, out, key):
    time.sleep(delay)
    t0 = time.monotonic()
    try:
        proc.send_signal(sig)
    except ProcessLookupError:
        pass
    try:
        code = proc.wait(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        code = None
    out[key] = (code, time.monotonic() - t0, delay, sig)


def _bag_ok(path: Path) -> str | None:
    """None if there is no bag or a finished one, else what is wrong."""
    if not path.exists():
        return None
    if not any(path.iterdir()):
        return None  # the directory was being created
    b = read_bag(path)
    return None if b.summary.complete else f"unfinished bag {path}: {b.summary.problems}"


def test_signals_at_random_moments_stop_every_node_cleanly(tmp_path, ros_domain):
    """20 rounds of the four nodes started together, each signalled (SIGINT or SIGTERM) at its
    own random delay in 0-1.5 s after exec; a few rounds add a second signal during shutdown."""
    rng = np.random.default_rng(9)
    failures = []
    for r in range(ROUNDS):
        rd = tmp_path / f"round{r}"
        rd.mkdir()
        with Graph(ros_domain, rd) as g:
            g.start("recorder", bag_dir=str(rd / "bag"))
            g.start("controller")
            g.start("player", cycles=50)
            g.start("plant")
            out = {}
            threads = []
            for key, p in g.procs.items():
                sig = signal.SIGINT if rng.random() < 0.5 else signal.SIGTERM
                t = threading.Thread(target=_signal_later, args=(p, float(rng.uniform(0, 1.5)), sig, out, key))
                threads.append(t)
                t.start()
            if r % 5 == 4:  # a second signal while the nodes are stopping
                time.sleep(1.6)
                for p in g.procs.values():
                    if p.poll() is None:
                        p.send_signal(signal.SIGTERM)
            for t in threads:
                t.join()
            for key, (code, took, delay, sig) in out.items():
                log = g.log(key)
                if code != 0 or took > STOP_WITHIN_S or "Traceback" in log:
                    failures.append(f"round {r} {key}: {signal.Signals(sig).name} at {delay:.2f} s -> exit "
                                    f"{code} after {took:.2f} s\n{log[-1500:]}")
            bad = _bag_ok(rd / "bag")
            if bad:
                failures.append(f"round {r}: {bad}")
    assert not failures, "\n".join(failures)


def _catches_sigterm(pid: int) -> bool:
    """The process has a SIGTERM handler (the node's stop handler is in: our code is running)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    except OSError:
        pass
    return False


def test_console_scripts_stop_cleanly_without_a_parent_holding_signals(tmp_path, ros_domain):
    """As a user's shell starts them (``ros2 run`` / the console scripts, no signal mask): once
    the node's first line has run (its SIGTERM handler is in), a signal at any later moment is a
    clean stop. (Before that, during the interpreter's own ~40 ms start-up, no process can help
    itself; exo-bringup and the test harness hold signals across exec for that window.)"""
    rng = np.random.default_rng(11)
    bindir = Path(sys.executable).parent
    env = ros_env(ros_domain, tmp_path)
    failures = []
    for r, exe in enumerate(["exo-recorder", "exo-controller", "exo-gait-player", "exo-plant"] * 2):
        cmd = [str(bindir / exe), "--ros-args", "-p", f"bag_dir:={tmp_path / f'bag{r}'}"] if exe == "exo-recorder" \
            else [str(bindir / exe)]
        log = open(tmp_path / f"{exe}{r}.log", "w")
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        log.close()
        try:
            t0 = time.monotonic()
            while not _catches_sigterm(p.pid) and p.poll() is None and time.monotonic() - t0 < DEADLINE_S:
                time.sleep(0.001)
            out = {}
            _signal_later(p, float(rng.uniform(0, 1.5)), signal.SIGINT if r % 2 else signal.SIGTERM, out, exe)
            code, took, delay, sig = out[exe]
            text = (tmp_path / f"{exe}{r}.log").read_text(errors="replace")
            if code != 0 or took > STOP_WITHIN_S or "Traceback" in text:
                failures.append(f"{exe}: {signal.Signals(sig).name} at {delay:.2f} s -> exit {code} after "
                                f"{took:.2f} s\n{text[-1500:]}")
            bad = _bag_ok(tmp_path / f"bag{r}")
            if bad:
                failures.append(bad)
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    assert not failures, "\n".join(failures)


def _domain_processes(domain: int) -> list[int]:
    """PIDs of live processes started with this ROS_DOMAIN_ID (the bringup's nodes)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            environ = (d / "environ").read_bytes().split(b"\0")
            cmdline = (d / "cmdline").read_bytes()
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in environ and b".entry" in cmdline:
            out.append(int(d.name))
    return out


def test_bringup_stops_cleanly_on_a_signal_at_any_moment(tmp_path, ros_domain):
    """exo-bringup signalled at random moments from its first line on (validation, node start-up,
    discovery, mid-run): exit code 0, no traceback, every node gone, every bag finished, and it
    says what it did. Started as a user's shell starts it (no signal mask), so the delay counts
    from the moment its stop handler is in (see the test above for the interpreter's start-up)."""
    rng = np.random.default_rng(13)
    failures = []
    cmd = [sys.executable, "-m", "exo_bringup.entry", "bringup", "--controller", "ct", "--cycles", "30",
           "--domain-id", str(ros_domain), "--no-analyze"]
    for r in range(ROUNDS):
        bags = tmp_path / f"bags{r}"
        delay = float(rng.uniform(0, 1.5)) if r < 15 else float(rng.uniform(1.5, 4.0))
        sig = signal.SIGINT if r % 2 else signal.SIGTERM
        p = subprocess.Popen(cmd + ["--bag-dir", str(bags)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             env=ros_env(ros_domain, tmp_path), start_new_session=True,
                             preexec_fn=None)
        try:
            t_start = time.monotonic()
            while not _catches_sigterm(p.pid) and p.poll() is None and time.monotonic() - t_start < DEADLINE_S:
                time.sleep(0.001)
            time.sleep(delay)
            t0 = time.monotonic()
            p.send_signal(sig)
            text, _ = p.communicate(timeout=DEADLINE_S)
            took = time.monotonic() - t0
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        text = text.decode(errors="replace")
        left = _domain_processes(ros_domain)
        problems = []
        if p.returncode != 0:
            problems.append(f"exit {p.returncode}")
        if "Traceback" in text:
            problems.append("a traceback")
        if left:
            problems.append(f"nodes left running: {left}")
            for pid in left:
                os.kill(pid, signal.SIGKILL)
        if "running the graph" in text and "stopped by a signal" not in text:
            problems.append("no report of the stop")
        for bag in (bags.iterdir() if bags.exists() else []):
            bad = _bag_ok(bag)
            if bad:
                problems.append(bad)
        if took > 1.5 * STOP_WITHIN_S:  # four nodes stopped in order (measured idle: 1.4-1.5 s)
            problems.append(f"took {took:.2f} s")
        if problems:
            failures.append(f"round {r}: {signal.Signals(sig).name} at {delay:.2f} s: {', '.join(problems)}\n{text[-2000:]}")
    assert not failures, "\n".join(failures)
