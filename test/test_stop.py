"""Stop handling (exo_ros_common.stop): a signal is a flag, held signals are delivered once the
handlers are in, and a process stuck after a stop signal is ended by the watchdog."""

import signal
import subprocess
import sys
import time

CHILD = """
import sys, time
from exo_ros_common import stop
stop.install()
stop.set_grace({grace})
print("ready", flush=True)
time.sleep(60)          # stuck: the flag is set, but nothing looks at it
print("never", flush=True)
"""


def test_a_stuck_process_is_ended_by_the_watchdog():
    p = subprocess.Popen([sys.executable, "-c", CHILD.format(grace=0.5)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    took = time.monotonic() - t0
    assert p.returncode == 0 and "never" not in out
    assert "the stop did not complete within 0.5 s of the signal" in err and 'File "<string>"' in err  # where it was
    assert took >= 0.5  # (not before its grace)


def test_signals_held_across_exec_are_delivered_to_the_flag():
    code = ("import signal, time\n"
            "from exo_ros_common import stop\n"
            "time.sleep(0.3)\n"                      # the signal arrives here, held
            "stop.install(watchdog=False)\n"
            "print('requested' if stop.requested() else 'not requested', flush=True)\n")
    from exo_ros_common.stop import block_for_child

    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         preexec_fn=block_for_child)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 0 and out.strip() == "requested"
