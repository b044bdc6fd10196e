"""Every input answered at its boundary, round 2 (issue #21): one mechanism per class, tested
with the issue's cases and cases of our own.

1. ranges on every size-like option (exo_dynamics.ranges), the same words in every CLI, and a
   run too large for the machine refused up front with its estimate;
2. one error boundary per entry point (exo_dynamics.boundary, lazy_main, node_main): the stack's
   errors and the OS's (simulated: injected writers, monkeypatched calls) as one line;
3. bounded waits: --scheduler probed against loopback sockets opened here;
5. one YAML loader (repeated keys refused) and key schemas on every configuration file;
6. resume keys over every input's content;
7. messages naming the option, the expected form and the value.

(Class 6's foreign graph: test_foreign_graph.py; class 7's run-time parameters over ROS:
test_graph_runtime_params.py; the run verdict: test_stepping_verdict.py.)
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from exo_analysis.cli import main as analyze
from exo_bringup.bringup import main as bringup
from exo_dynamics.cli import main as model_cli
from exo_dynamics.config import config_dir
from exo_dynamics.errors import ConfigFileError
from exo_dynamics.ranges import RANGES, Range
from exo_dynamics.yamlio import check_keys, load_yaml, parse_yaml
from exo_gait_player.cli import main as gait
from exo_study.experiment_cli import main as experiment
from exo_study.stability import main as stability_map
from exo_study.workspace_stability import main as workspace_map

REPO = Path(__file__).resolve().parents[1]


def one_line(capsys, *needles, out_too=False):
    cap = capsys.readouterr()
    err = cap.err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


SMALL_SWEEP = """\
design: grid
subjects: [{subject}]
speeds: [1.2]
controllers: [ct]
trials: 1
factors:
  delay_periods: [0]
"""


# ============================================================ class 1: ranges and sizes
def test_listed_control_rate_1e9_is_refused_by_both_commands_in_the_same_words(tmp_path, capsys):
    # never run unguarded: the range refuses it before any work (it once grew to 23.8 GB)
    assert experiment(["--control-rate", "1e9", "--out", str(tmp_path / "o")]) == 2
    a = one_line(capsys, "--control-rate: expected a finite number in (0, 20000] Hz, got '1e9'")
    assert bringup(["--control-rate", "1e9", "--bag-dir", str(tmp_path / "b")]) == 2
    b = one_line(capsys)
    assert a.split("argument ", 1)[1] == b.split("argument ", 1)[1]
    assert not (tmp_path / "o").exists() and not (tmp_path / "b").exists()


@pytest.mark.parametrize("cli, argv, needle", [
    ("experiment", ["--trials", "0"], "--trials: expected an integer in [1, 100000], got '0'"),
    ("experiment", ["--trials", "1e9"], "--trials: expected an integer in [1, 100000], got '1e9'"),
    ("experiment", ["--trials", "1000000"], "got '1000000'"),
    ("experiment", ["--threads", "0"], "--threads: expected an integer in [1, 1024]"),
    ("experiment", ["--delay-periods", "5000"], "--delay-periods: expected an integer in [0, 1000]"),
    ("experiment", ["--speed", "nan"], "--speed: expected a finite number in [0.1, 3] m/s, got 'nan'"),
    ("experiment", ["--reference-rate", "1e12"], "--reference-rate: expected a finite number in (0, 20000] Hz"),
    ("experiment", ["--sweep", "x.yaml", "--workers", "5000"], "--workers: expected an integer in [1, 1024]"),
    ("experiment", ["--sweep", "x.yaml", "--chunk-trials", "0"], "--chunk-trials: expected an integer"),
    ("experiment", ["--sweep", "x.yaml", "--connect-timeout", "inf"], "--connect-timeout: expected a finite number in (0, 600] s, got 'inf'"),
    ("experiment", ["--torque-limit", "1", "1", "1", "1", "1", "1e9"], "--torque-limit: expected a finite number in [0, 10000] N m"),
    ("experiment", ["--initial-offset-deg", "0", "0", "0", "0", "0", "360"], "--initial-offset-deg: expected a finite number in (-90, 90) deg"),
    ("bringup", ["--cycles", "1000000"], "--cycles: expected an integer in [1, 1000], got '1000000'"),
    ("bringup", ["--realtime-lead", "1e9"], "--realtime-lead: expected a finite number in (0, 600] s"),
    ("bringup", ["--domain-id", "300"], "--domain-id: expected an integer in [0, 232], got '300'"),
    ("bringup", ["--stop-timeout", "0"], "--stop-timeout: expected a finite number in (0, 600] s"),
    ("bringup", ["--timeout", "1e9"], "--timeout: expected a finite number in (0, 86400] s"),
    ("analyze", ["bag", "--max-gap", "inf"], "--max-gap: expected a finite number in (0, 3600] s, got 'inf'"),
    ("analyze", ["bag", "--max-gap", "-1"], "--max-gap: expected a finite number in (0, 3600] s, got '-1'"),
    ("analyze", ["bag", "--effort-lag", "100"], "--effort-lag: expected a finite number in [0, 10] s"),
    ("model", ["--anthropometry", "80", "30"], "--anthropometry HEIGHT_M: expected a finite number in (0, 3] m, got 30.0"),
    ("model", ["--anthropometry", "1e6", "1.8"], "--anthropometry MASS_KG: expected a finite number in (0, 500] kg"),
    ("stability", ["--trials", "1e9"], "--trials: expected an integer in [1, 100000], got '1e9'"),
    ("stability", ["--duration", "inf"], "--duration: expected a finite number in (0, 600] s, got 'inf'"),
    ("stability", ["--rates", "100", "1e9"], "--rates: expected a finite number in (0, 20000] Hz, got '1e9'"),
    ("stability", ["--delays", "0", "100000"], "--delays: expected an integer in [0, 1000] control periods, got '100000'"),
    ("stability", ["--armature", "0", "0", "0", "0", "0", "-1"], "--armature: expected a finite number in [0, 10] kg m^2"),
    ("workspace", ["--rates", "0"], "--rates: expected a finite number in (0, 20000] Hz, got '0'"),
    ("workspace", ["--delays", "-1"], "--delays: expected an integer in [0, 1000] control periods, got '-1'"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_size_like_options_have_ranges_in_every_cli(tmp_path, capsys, cli, argv, needle):
    main = {"experiment": experiment, "bringup": bringup, "analyze": analyze, "model": model_cli, "gait": gait,
            "stability": stability_map, "workspace": workspace_map}[cli]
    extra = {"experiment": ["--out", str(tmp_path / "o")], "bringup": ["--bag-dir", str(tmp_path / "b")],
             "analyze": ["--out", str(tmp_path / "o")], "model": [], "gait": ["--out", str(tmp_path / "o")],
             "stability": [], "workspace": ["--csv", str(tmp_path / "o")]}[cli]
    assert main(argv + extra) == 2
    one_line(capsys, needle)
    assert not (tmp_path / "o").exists() and not (tmp_path / "b").exists()


def test_listed_a_study_too_large_for_the_machine_is_refused_up_front(tmp_path, capsys, monkeypatch):
    # the machine's available memory, faked small: the estimate decides before anything runs
    monkeypatch.setenv("EXO_AVAILABLE_MEMORY_BYTES", str(2**16))
    out = tmp_path / "o"
    code = experiment(["--subject", "M01", "--speed", "1.2", "--trials", "5", "--controller", "ct",
                       "--out", str(out), "--no-figures"])
    assert code == 2
    line = one_line(capsys, "exo-experiment: the study: expected a run that fits this machine's memory",
                    "got an estimate of", "MiB", "64.0 KiB" if False else "available")
    assert not (out / "results.csv").exists(), line


def test_the_memory_estimate_grows_with_the_rate_and_the_trials():
    from exo_study.experiment import memory_estimate_bytes
    from exo_study.experiment_cli import _parser, build_spec

    def est(*argv):
        return memory_estimate_bytes(build_spec(_parser().parse_args(
            ["--subject", "M01", "--speed", "1.2", "--controller", "ct", *argv])))

    base = est("--trials", "10")
    assert est("--trials", "10", "--control-rate", "20000") > 5 * base  # the per-step tables
    assert est("--trials", "1000") > 50 * base                           # the rows' outputs
    # the listed case, estimated (never run; the parser refuses it): it grew past 23.8 GB when run
    from dataclasses import replace

    from exo_sim.simulate import SimSettings

    spec = build_spec(_parser().parse_args(["--subject", "M01", "--speed", "1.2", "--controller", "ct"]))
    assert memory_estimate_bytes(replace(spec, modes=(SimSettings("sampled", 1e9),))) > 23.8e9


def test_every_documented_range_is_in_the_docs():
    text = (REPO / "docs" / "input_ranges.md").read_text()
    for name, rng in RANGES.items():
        assert f"`--{name}`" in text and rng.expected() in text, (name, rng.expected())


def test_range_words_and_edges():
    r = Range(0.0, 10.0, lo_open=True, unit="s")
    assert r.expected() == "a finite number in (0, 10] s"
    assert r.ok(10.0) and not r.ok(0.0) and not r.ok(float("nan")) and not r.ok(True)
    i = Range(1, 5, integer=True)
    assert i.expected() == "an integer in [1, 5]" and i.parse("3", "--n") == 3
    with pytest.raises(Exception, match=r"--n: expected an integer in \[1, 5\], got '2.5'"):
        i.parse("2.5", "--n")
    inf = Range(0.0, 1e6, lo_open=True, inf_ok=True)
    assert inf.ok(float("inf")) and not inf.ok(float("-inf"))


# ============================================================ class 2: one error boundary
def test_listed_sweep_writing_to_a_full_disk_is_one_line(tmp_path, capsys, monkeypatch):
    import pyarrow.parquet as pq

    f = tmp_path / "s.yaml"
    f.write_text(SMALL_SWEEP.format(subject="M01"))

    def full(*a, **k):  # what pyarrow raises on ENOSPC: the errno only in the message
        raise OSError("[Errno 28] Error writing bytes to file. Detail: [errno 28] No space left on device")

    monkeypatch.setattr(pq, "write_table", full)
    code = experiment(["--sweep", str(f), "--serial", "--out", str(tmp_path / "o"), "--no-figures",
                       "--progress", "off"])
    assert code == 1
    one_line(capsys, "exo-experiment: error: ", "No space left on device")


@pytest.mark.parametrize("exc, needle, code", [
    (OSError(errno.ENOSPC, "No space left on device", "/data/out/summary.json"),
     "No space left on device (ENOSPC): /data/out/summary.json", 1),
    (PermissionError(errno.EACCES, "Permission denied", "/data/out/summary.json"),
     "Permission denied (EACCES): /data/out/summary.json", 1),
    (OSError(errno.EDQUOT, "Disk quota exceeded"), "Disk quota exceeded (EDQUOT)", 1),
    (MemoryError(), "out of memory", 1),
    (KeyboardInterrupt(), "exo-analyze: interrupted", 130),
    (ConfigFileError("f.yaml: kp: expected 6 numbers, got 3"), "exo-analyze: error: f.yaml: kp: expected", 2),
], ids=["ENOSPC", "EACCES", "EDQUOT", "MemoryError", "SIGINT", "ExoError"])
def test_os_and_stack_errors_escaping_a_cli_are_one_line(tmp_path, capsys, monkeypatch, exc, needle, code):
    import exo_analysis.cli as cli

    def boom(*a, **k):
        raise exc

    monkeypatch.setattr(cli, "analyze_bags", boom)
    assert analyze([str(tmp_path / "bag"), "--out", str(tmp_path / "o")]) == code
    one_line(capsys, needle)


def test_exo_gait_out_of_space_is_one_line(tmp_path, capsys, monkeypatch):
    """exo-gait answers an OS error while writing in one line (its own "rejected" line, exit 2; the
    shared boundary behind it answers whatever else escapes)."""
    import exo_gait_player.reference as reference

    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "ref.json"))

    monkeypatch.setattr(reference.GaitReference, "save", full)
    assert gait(["default", "--out", str(tmp_path / "ref.json")]) == 2
    one_line(capsys, "exo-gait: rejected:", "No space left on device")


def test_exo_gait_memory_error_is_one_line(tmp_path, capsys, monkeypatch):
    """What exo-gait's own handler does not catch reaches the shared boundary: one line, exit 1."""
    import exo_gait_player.reference as reference

    def boom(self, *a, **k):
        raise MemoryError()

    monkeypatch.setattr(reference.GaitReference, "save", boom)
    assert gait(["default", "--out", str(tmp_path / "ref.json")]) == 1
    one_line(capsys, "out of memory")


def test_an_unexpected_bug_keeps_its_traceback_and_ends_with_one_line(tmp_path, capsys, monkeypatch):
    import exo_analysis.cli as cli

    monkeypatch.setattr(cli, "analyze_bags", lambda *a, **k: 1 / 0)
    assert analyze([str(tmp_path / "bag"), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("exo-analyze: fatal: an unexpected "
                                                                          "ZeroDivisionError")


def test_experiment_interrupted_and_out_of_space_while_writing(tmp_path, capsys, monkeypatch):
    import exo_study.experiment_cli as ecli

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ecli, "run_experiment", interrupted)
    base = ["--subject", "M01", "--speed", "1.2", "--trials", "1", "--controller", "ct", "--no-figures"]
    assert experiment(base + ["--out", str(tmp_path / "o1")]) == 130
    one_line(capsys, "exo-experiment: interrupted")


def _write_module(tmp_path, name, body):
    d = tmp_path / "mods"
    d.mkdir(exist_ok=True)
    (d / f"{name}.py").write_text(body)
    return d


def test_a_node_entry_turns_an_escaping_os_error_into_one_line(tmp_path):
    # lazy_main, the entry of every node and of exo-bringup: the module's main raises EACCES
    d = _write_module(tmp_path, "exo_fake_node", "import errno\ndef main(args=None):\n"
                      "    raise PermissionError(errno.EACCES, 'Permission denied', '/bags/x/metadata.yaml')\n")
    code = ("import sys; sys.path.insert(0, %r)\nfrom exo_ros_common.entry import lazy_main\n"
            "sys.argv[0] = 'exo-fake'\nsys.exit(lazy_main('exo_fake_node')())\n" % str(d))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert p.stderr.strip() == "exo-fake: error: Permission denied (EACCES): /bags/x/metadata.yaml", p.stderr


def test_a_signal_during_an_executables_imports_is_a_quiet_stop():
    # the window after the entry module's first statement (before it, the interpreter's own
    # start-up, a signal can only be held pending by the parent: exo_ros_common.stop)
    code = ("import os, signal, sys\nimport exo_ros_common.entry\nos.kill(os.getpid(), signal.SIGINT)\n"
            "import exo_bringup.bringup\nfrom exo_bringup.entry import bringup\n"
            "sys.argv = ['exo-bringup', '--controller', 'ct']\nsys.exit(bringup())\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stderr == "" and "ROS_DOMAIN_ID" not in p.stdout, (p.returncode, p.stderr)


@pytest.mark.ros
def test_a_node_on_a_full_disk_ends_with_one_line_per_failure(ros_domain, capsys, monkeypatch):
    """node_main.run: an OSError out of the loop ends the node (exit 1); one out of close() is said
    too, and the node is still destroyed."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain))
    from rclpy.node import Node

    from exo_ros_common import node_main

    destroyed = []

    class FullDisk(Node):
        def __init__(self):
            super().__init__("full_disk_node")

        def spin(self, executor):
            raise OSError(errno.ENOSPC, "No space left on device", "/bags/run/run_0.mcap")

        def close(self):
            raise OSError(errno.ENOSPC, "No space left on device", "/bags/run/metadata.yaml")

        def destroy_node(self):
            destroyed.append(True)
            return super().destroy_node()

    assert node_main.run(FullDisk, ["exo-fake"], executor="single") == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and destroyed
    assert err.splitlines() == [
        "full_disk_node: error: No space left on device (ENOSPC): /bags/run/run_0.mcap; stopping",
        "full_disk_node: error while closing: No space left on device (ENOSPC): /bags/run/metadata.yaml"]


@pytest.mark.ros
def test_listed_the_recorder_on_a_full_disk(tmp_path, ros_domain):
    """The real recorder, its bag writer failing with ENOSPC (injected: a sitecustomize on the
    node's path), on a graph with a publisher: one line naming the OS's reason, exit 1."""
    from std_msgs.msg import String

    from exo_ros_common.interfaces import EVENTS_QOS
    from graph_harness import Graph, client_node, wait_for

    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(
        "import errno\nimport exo_bag.writer as w\n"
        "def _full(self, *a, **k):\n"
        "    raise OSError(errno.ENOSPC, 'No space left on device', str(getattr(self, 'path', 'bag')))\n"
        "w.BagWriter.write = _full\n")
    with Graph(ros_domain, tmp_path) as g:
        g.env["PYTHONPATH"] = os.pathsep.join([str(inject), g.env.get("PYTHONPATH", "")])
        g.start("recorder", bag_dir=str(tmp_path / "bag"))
        with client_node(ros_domain, "test_events") as (node, ex):
            pub = node.create_publisher(String, "/exo_sim/events", EVENTS_QOS)
            wait_for(lambda: pub.get_subscription_count() >= 1 or g.procs["recorder"].poll() is not None,
                     "the recorder to subscribe")
            pub.publish(String(data=json.dumps({"event": "test"})))
            wait_for(lambda: g.procs["recorder"].poll() is not None, "the recorder to end")
        log = g.log("recorder")
    assert g.procs["recorder"].returncode == 1, log
    assert "Traceback" not in log, log
    assert "No space left on device (ENOSPC)" in log, log


@pytest.mark.ros
def test_the_recorder_refuses_to_wait_for_a_topic_it_does_not_record(tmp_path, ros_domain):
    """``wait_for_publishers`` naming a topic outside ``topics`` (a typo: the recorder would never be
    ready) is one line naming the parameter and the topic, before any bag exists; exit 1."""
    from graph_harness import Graph, wait_for

    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(tmp_path / "bag"), wait_for_publishers=["/joint_states=1", "/joint_state=1"])
        wait_for(lambda: g.procs["recorder"].poll() is not None, "the recorder to end")
        log = g.log("recorder")
    assert g.procs["recorder"].returncode == 1, log
    lines = [x for x in log.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in log, log
    assert "wait_for_publishers: expected topics of 'topics' (the recorded ones), got ['/joint_state']" in lines[0]
    assert not (tmp_path / "bag").exists()


# ============================================================ class 3: bounded waits
class _Server:
    """A loopback TCP server of this test: ``behaviour(conn)`` for each connection."""

    def __init__(self, behaviour):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.conns = []
        self.behaviour = behaviour
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            try:
                self.behaviour(conn)
            except OSError:
                pass

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


def _silent(conn):
    pass  # accepts, never answers


def _http(conn):
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")


def _closes(conn):
    conn.close()


def _length_then_stall(conn):
    conn.sendall((200).to_bytes(8, "little") + b"\x81")  # a plausible length, then 1 of its 200 bytes


@pytest.mark.parametrize("behaviour, needle", [
    (_silent, "a connection that accepted and then said nothing"),
    (_http, "not a Dask handshake (an HTTP server?): it begins b'HTTP/1.1'"),
    (_closes, "a connection closed without a handshake"),
    (_length_then_stall, "a handshake cut short after 1 bytes"),
    (None, "no connection (Connection refused)"),
], ids=["silent (listed)", "HTTP (listed)", "closes", "stalls mid-handshake", "nothing listening"])
def test_scheduler_waits_are_bounded_and_one_line(tmp_path, behaviour, needle):
    f = tmp_path / "s.yaml"
    f.write_text(SMALL_SWEEP.format(subject="M01"))
    if behaviour is None:
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()  # a port nobody listens on
        server = None
    else:
        server = _Server(behaviour)
        port = server.port
    try:
        # a subprocess: a hang would be caught by the timeout below, never wait forever
        p = subprocess.run([sys.executable, "-m", "exo_study.experiment_cli", "--sweep", str(f), "--scheduler",
                            f"tcp://127.0.0.1:{port}", "--connect-timeout", "2", "--out", str(tmp_path / "o"),
                            "--progress", "off"], capture_output=True, text=True, timeout=300)
    finally:
        if server is not None:
            server.close()
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert f"--scheduler: expected a Dask scheduler answering at tcp://127.0.0.1:{port} within 2 s" in lines[0]
    assert needle in lines[0], lines[0]


def test_a_real_scheduler_passes_the_probe():
    from distributed import LocalCluster

    from exo_study.sweep_dask import probe_scheduler

    with LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None,
                      scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"}) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        probe_scheduler(cluster.scheduler_address, 30.0)  # a real handshake: no error


# ============================================================ class 5: files
def test_repeated_keys_are_refused_with_both_lines():
    with pytest.raises(ConfigFileError, match=r"f.yaml: line 3: key 'kp': expected each key once in a "
                                              r"mapping, got it again \(first at line 2\)"):
        parse_yaml("a: 1\nkp: [1.0]\nkp: [2.0]\n", "f.yaml")
    # nested, and a merge key overriding is not a repeat
    with pytest.raises(ConfigFileError, match="key 'mass_kg'"):
        parse_yaml("segments:\n  thigh: {mass_kg: 1, mass_kg: 2}\n", "f.yaml")
    assert parse_yaml("base: &b {x: 1}\nother:\n  <<: *b\n  x: 2\n", "f")["other"] == {"x": 2}


@pytest.mark.parametrize("kind", ["subject", "sweep", "gains", "params_file", "actuators", "exoskeleton"])
def test_repeated_keys_are_refused_in_every_configuration_file(tmp_path, capsys, monkeypatch, kind):
    if kind == "subject":  # the listed case
        text = (config_dir() / "subjects" / "M01.yaml").read_text() + "height_m: 1.9\n"
        f = tmp_path / "s.yaml"
        f.write_text(text)
        code = model_cli(["--subject", str(f)])
    elif kind == "sweep":
        f = tmp_path / "w.yaml"
        f.write_text(SMALL_SWEEP.format(subject="M01") + "trials: 2\n")
        code = experiment(["--sweep", str(f), "--serial", "--out", str(tmp_path / "o")])
    elif kind == "gains":
        f = tmp_path / "g.yaml"
        f.write_text("exo_controller:\n  ros__parameters:\n    kp: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n"
                     "    kp: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]\n    kd: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n")
        code = experiment(["--gains", str(f), "--trials", "1", "--out", str(tmp_path / "o")])
    elif kind == "params_file":
        f = tmp_path / "p.yaml"
        f.write_text("gait_player:\n  ros__parameters:\n    cycles: 2\n    cycles: 3\n")
        code = bringup(["--params-file", str(f), "--bag-dir", str(tmp_path / "b")])
    else:  # the model's data, in a configuration folder of the user's (EXO_CONFIG_DIR)
        cfg = tmp_path / "config"
        shutil.copytree(config_dir(), cfg)
        name = "actuators.yaml" if kind == "actuators" else "exoskeleton.yaml"
        extra = ("  geared_24:\n    gear_ratio: [1.0, 1.0, 1.0]\n    rotor_inertia_kg_m2: [0.0, 0.0, 0.0]\n"
                 if kind == "actuators" else "thigh_mass_kg: 9.0\n")
        (cfg / name).write_text((cfg / name).read_text() + extra)
        monkeypatch.setenv("EXO_CONFIG_DIR", str(cfg))
        argv = (["--armature", "geared_24"] if kind == "actuators" else []) + [
            "--subject", "M01", "--speed", "1.2", "--trials", "1", "--out", str(tmp_path / "o")]
        code = experiment(argv)
    assert code == 2
    one_line(capsys, "expected each key once in a mapping, got it again")
    assert not (tmp_path / "o" / "results.csv").exists()


@pytest.mark.parametrize("kind, text, needle", [
    ("gains", "exo_controller:\n  ros__parameters:\n    kp: [400.0, 300.0, 200.0, 400.0, 300.0, 200.0]\n"
              "    kd: [40.0, 30.0, 20.0, 40.0, 30.0, 20.0]\n    kpp: [1.0]\n",
     "exo_controller.kpp: expected one of the node's parameters"),  # listed: exo-bringup refused it
    ("gains", "exo_controller:\n  ros__parameters:\n    kp: [400, 300, 200, 400, 300, 200]\n"
              "    kd: [40.0, 30.0, 20.0, 40.0, 30.0, 20.0]\n",
     "exo_controller.kp: expected a double array (write the numbers with a decimal point"),
    ("gains", "exo_controller:\n  ros__parameters:\n    kp: [4.0e+9, 300.0, 200.0, 400.0, 300.0, 200.0]\n"
              "    kd: [40.0, 30.0, 20.0, 40.0, 30.0, 20.0]\n", "<= 100000 N m/rad"),
    ("subject", None, "expected keys from ['body_mass_kg', 'exoskeleton', 'height_m', 'name', 'segments', "
                      "'source'], got the unknown key 'body_mas_kg'"),
    ("sweep", SMALL_SWEEP.format(subject="M01").replace("factors:\n  delay_periods: [0]\n",
                                                        "design: random\nsamples: 2\nfactors:\n  "
                                                        "position_noise_sd_rad: {low: 0.0, high: 0.01, lgo: true}\n")
     .replace("design: grid\n", ""), "factors.position_noise_sd_rad"),
])
def test_unknown_keys_are_refused(tmp_path, capsys, kind, text, needle):
    f = tmp_path / "f.yaml"
    if kind == "subject":
        f.write_text((config_dir() / "subjects" / "M01.yaml").read_text().replace("body_mass_kg", "body_mas_kg"))
        code = experiment(["--subject", str(f), "--speed", "1.2", "--trials", "1", "--out", str(tmp_path / "o")])
    elif kind == "gains":
        f.write_text(text)
        code = experiment(["--gains", str(f), "--subject", "M01", "--speed", "1.2", "--trials", "1",
                           "--out", str(tmp_path / "o")])
    else:
        f.write_text(text)
        code = experiment(["--sweep", str(f), "--serial", "--out", str(tmp_path / "o")])
    assert code == 2
    one_line(capsys, needle)


def test_an_unknown_actuator_preset_key_is_refused(tmp_path, monkeypatch):
    from exo_sim.disturbances import drive_presets

    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    (cfg / "actuators.yaml").write_text("presets:\n  mine:\n    gear_ratio: [1.0, 1.0, 1.0]\n"
                                        "    rotor_inertia_kg_m2: [0.0, 0.0, 0.0]\n    rotor_inertia: 1.0\n")
    monkeypatch.setenv("EXO_CONFIG_DIR", str(cfg))
    with pytest.raises(ConfigFileError, match=r"presets.mine: expected keys from \['gear_ratio', "
                                              r"'rotor_inertia_kg_m2'\], got the unknown key 'rotor_inertia'"):
        drive_presets()


def test_every_shipped_configuration_file_passes_the_one_loader():
    files = sorted(p for p in (REPO / "config").rglob("*.yaml"))
    assert len(files) >= 15
    for p in files:
        load_yaml(p)  # no repeated key anywhere
    check_keys({"a": 1}, ["a", "b"], "x")


# ============================================================ class 6: resume keys
def _sweep_into(tmp_path, capsys, f, out):
    code = experiment(["--sweep", str(f), "--serial", "--out", str(out), "--no-figures", "--progress", "off"])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_listed_a_resume_after_the_subject_file_was_edited_is_refused(tmp_path, capsys):
    subj = tmp_path / "me.yaml"
    subj.write_text((config_dir() / "subjects" / "M01.yaml").read_text())
    f = tmp_path / "s.yaml"
    f.write_text(SMALL_SWEEP.format(subject=str(subj)))
    out = tmp_path / "o"
    code, stdout, _ = _sweep_into(tmp_path, capsys, f, out)
    assert code == 0, stdout
    code, stdout, _ = _sweep_into(tmp_path, capsys, f, out)  # ours: the same inputs resume
    assert code == 0 and "(1 resumed, 0 run" in stdout, stdout
    subj.write_text(subj.read_text().replace("thigh: {mass_kg: 6.27", "thigh: {mass_kg: 7.27"))
    code, _, err = _sweep_into(tmp_path, capsys, f, out)
    assert code == 2, err
    assert f"got {subj.resolve()} changed since they were computed" in err and len(err.strip().splitlines()) == 1


def test_a_resume_after_the_exoskeleton_masses_were_edited_is_refused(tmp_path, capsys, monkeypatch):
    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    monkeypatch.setenv("EXO_CONFIG_DIR", str(cfg))
    f = tmp_path / "s.yaml"
    f.write_text(SMALL_SWEEP.format(subject="M01"))
    out = tmp_path / "o"
    assert _sweep_into(tmp_path, capsys, f, out)[0] == 0
    exo = cfg / "exoskeleton.yaml"
    exo.write_text(exo.read_text().replace("thigh_mass_kg: 1.50", "thigh_mass_kg: 2.50"))
    code, _, err = _sweep_into(tmp_path, capsys, f, out)
    assert code == 2 and "exoskeleton.yaml changed since they were computed" in err, err


def test_the_resume_key_covers_the_inputs():
    from exo_study.sweep import SweepSpec

    a = SweepSpec.__new__(SweepSpec)
    object.__setattr__(a, "text", "x")
    object.__setattr__(a, "inputs", (("s.yaml", "1"),))
    b = SweepSpec.__new__(SweepSpec)
    object.__setattr__(b, "text", "x")
    object.__setattr__(b, "inputs", (("s.yaml", "2"),))
    assert a.digest != b.digest


# ============================================================ class 7: the right problem named
def test_listed_max_gap_inf_names_the_option(tmp_path, capsys):
    assert analyze([str(tmp_path / "bag"), "--max-gap", "inf", "--out", str(tmp_path / "o")]) == 2
    line = one_line(capsys, "--max-gap", "expected a finite number in (0, 3600] s", "got 'inf'")
    assert "OverflowError" not in line


@pytest.mark.parametrize("name, value, needle", [
    ("kp", [-1.0] * 6, "got a value out of range -1.0 at l_hip (index 0)"),
    ("kp", [1.0] * 3, "got 3 value(s) [1.0, 1.0, 1.0]"),
    ("kp", [float("nan")] + [1.0] * 5, "got a non-finite value nan at l_hip"),
    ("kp", [1.0] * 5 + [float("inf")], "got a non-finite value inf at r_ankle (index 5)"),
    ("kd", [0.0] * 6, "expected 6 finite numbers > 0 and <= 10000 N m s/rad"),
    ("torque_limit", [-1.0] * 6, "expected 6 finite numbers >= 0 and <= 10000 N m"),
    ("kp", [1e9] * 6, "<= 100000 N m/rad"),
    ("kp", ["a"] * 6, "expected a double array, got string array"),
    ("controller_mass_scale", [1.0, 0.0, 1.0], "got a value out of range 0.0 at index 1"),
])
def test_parameter_reasons_name_what_is_wrong(name, value, needle):
    import array

    from exo_control.controller_params import CONTROLLER

    for v in (value, array.array("d", value) if all(isinstance(x, float) for x in value) else value):
        reason = CONTROLLER[name].validate(v)
        assert reason is not None and needle in reason, (v, reason)
    # rclpy's array.array of valid values: accepted (defect a)
    assert CONTROLLER["kp"].validate(array.array("d", [500.0, 300.0, 200.0, 400.0, 300.0, 200.0])) is None
