"""exo-analyze on bags written with known signals (round trip) and on damaged bags.

The bags are written with the stack's own BagWriter and CDR encoders, so every number the
analysis should find is known in advance; damaged cases must give a report, never a traceback.
"""

import json

import numpy as np
import pytest

from exo_dynamics.joints import COORDINATE_NAMES, JOINT_NAMES, TRUNK_UPRIGHT
from exo_gait_player.default import default_reference
from exo_gait_player.reference import encode_broadcast
from exo_analysis.analysis import analyze_bags, load_bag
from exo_analysis.cli import main as analyze_main
from exo_bag.writer import BagWriter
from exo_bag.cdr import encode_joint_state, encode_string

REF = default_reference(1.2)
OFFSET_DEG = np.array([1.0, -2.0, 0.5, 3.0, -1.5, 2.5])      # model-angle offset of the plant
TORQUE = np.array([10.0, -5.0, 2.0, 8.0, -4.0, 1.0])        # N m, constant


def write_bag(path, *, cycles=1, settings=None, drop_desired=(), drop_states=(), names=None,
              nan_states=(), extra_topic=False, desired=True, state=True, second_cycle_sine=False,
              references=None, safe_states=(), events=()):
    """A bag like the plant's: 1 kHz states (q_d + offset), 100 Hz desired, the reference."""
    T = REF.period
    settings = settings or {"controller": "pd", "subject": "M01", "speed_m_s": 1.2, "mode": "lockstep",
                            "control_rate_hz": 1000.0, "seed": 0,
                            "effort_convention": "joint_states effort = torque held over the control period ending at the stamp"}
    with BagWriter(path, settings={**settings, "settings_json": json.dumps(settings)}) as w:
        ch_ref = w.add_topic("/gait_reference", "std_msgs/msg/String")
        for i, text in enumerate(references or [encode_broadcast(REF, 0, cycles, 100.0)]):
            w.write(ch_ref, encode_string(text), 1 + i)
        if events:
            ch_e = w.add_topic("/exo_sim/events", "std_msgs/msg/String")
            for i, e in enumerate(events):
                w.write(ch_e, encode_string(json.dumps(e)), 2 + i)
        if desired:
            ch_d = w.add_topic("/desired_joint_states", "sensor_msgs/msg/JointState")
            for k in range(int(np.ceil(cycles * T / 0.01 - 1e-9))):
                if k in drop_desired:
                    continue
                q, qd, _ = REF.evaluate(k * 0.01)
                w.write(ch_d, encode_joint_state(k * 10_000_000, JOINT_NAMES, q, qd), 10 + k)
        if state:
            ch_s = w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
            for k in range(int(np.ceil(cycles * T / 0.001 - 1e-9)) + 1):
                if k in drop_states:
                    continue
                t = k * 0.001
                q, qd, _ = REF.evaluate(t)
                off = np.radians(OFFSET_DEG)
                if second_cycle_sine and t >= T:
                    off = np.radians(OFFSET_DEG) * np.sin(2 * np.pi * (t - T) / T * 4)
                pos = [TRUNK_UPRIGHT, *(q + off), 0.0, 0.0]
                if k in nan_states:
                    pos[2] = float("nan")
                nm = list(COORDINATE_NAMES) if names is None or k % 2 else names
                order = [list(COORDINATE_NAMES).index(n) for n in nm]
                tau = np.zeros(6) if k in safe_states else TORQUE
                vals = [np.array(pos)[order], np.array([0.0, *qd, 0.0, 0.0])[order],
                        np.array([0.0, *tau, 0.0, 0.0])[order]]
                w.write(ch_s, encode_joint_state(k * 1_000_000, nm, *vals,
                                                 frame_id="safe_torque" if k in safe_states else ""), 10_000 + k)
        if extra_topic:
            ch_x = w.add_topic("/cmd_vel", "geometry_msgs/msg/Twist")
            w.write(ch_x, b"\x00\x01\x00\x00" + bytes(48), 5)
    return path


def test_round_trip_known_metrics(tmp_path):
    rows, traces, problems = analyze_bags([write_bag(tmp_path / "b")])
    assert problems[str(tmp_path / "b")] == []
    (r,) = rows
    # error q_d - q = -offset in model angles; clinical sign flips the knees; magnitudes are |offset|
    for j, name in enumerate(JOINT_NAMES):
        assert r[f"rmse_{name}_deg"] == pytest.approx(abs(OFFSET_DEG[j]), abs=1e-9)
        assert r[f"torque_rms_{name}_nm"] == pytest.approx(abs(TORQUE[j]), abs=1e-12)
    assert r["rmse_deg"] == pytest.approx(np.abs(OFFSET_DEG).mean(), abs=1e-9)
    assert r["max_error_deg"] == pytest.approx(np.abs(OFFSET_DEG).max(), abs=1e-9)
    assert r["sse_deg"] == pytest.approx(np.abs(OFFSET_DEG).mean(), abs=1e-9)
    assert r["samples"] == int(np.ceil(REF.period / 0.01 - 1e-9)) and r["coverage"] == 1.0
    assert (r["controller"], r["mode"], r["condition"]) == ("pd", "sampled@1000Hz", "M01 (1.2 m/s)")


def test_cycles_are_split(tmp_path):
    rows, _, _ = analyze_bags([write_bag(tmp_path / "b", cycles=2, second_cycle_sine=True)])
    assert [r["cycle"] for r in rows] == [0, 1]
    assert rows[0]["rmse_l_hip_deg"] == pytest.approx(1.0, abs=1e-9)
    # cycle 2: offset x sin(4 cycles per gait cycle): RMSE = |offset| / sqrt(2) (whole periods)
    assert rows[1]["rmse_l_hip_deg"] == pytest.approx(1.0 / np.sqrt(2), rel=0.02)


def test_bare_mcap_and_pd_improvement(tmp_path):
    a = write_bag(tmp_path / "pd")
    s = {"controller": "ct", "subject": "M01", "speed_m_s": 1.2, "mode": "lockstep", "control_rate_hz": 1000.0,
         "effort_convention": "joint_states effort = torque held over the control period ending at the stamp"}
    b = write_bag(tmp_path / "ct", settings=s)
    rows, _, _ = analyze_bags([a, next(b.glob("*.mcap"))])
    assert {r["controller"] for r in rows} == {"pd", "ct"}
    ct = [r for r in rows if r["controller"] == "ct"][0]
    assert ct["improvement_vs_pd_percent"] == pytest.approx(0.0, abs=1e-9)  # same signals


def test_gaps_are_reported_and_skipped(tmp_path):
    path = write_bag(tmp_path / "b", drop_desired=range(20, 30), drop_states=range(500, 560))
    rows, _, problems = analyze_bags([path])
    text = " ".join(problems[str(path)])
    assert "10 samples missing" in text
    assert "no measured state" in text and "cycle 0:" in text
    (r,) = rows
    assert r["coverage"] < 1 and r["rmse_l_hip_deg"] == pytest.approx(1.0, abs=1e-9)


def test_changing_joint_order_and_nan(tmp_path):
    shuffled = list(reversed(COORDINATE_NAMES))
    path = write_bag(tmp_path / "b", names=shuffled, nan_states=(100, 101))
    rows, _, problems = analyze_bags([path])
    assert rows[0]["rmse_r_ankle_deg"] == pytest.approx(2.5, abs=1e-9)  # matched by name
    assert any("joint-name lists" in p for p in problems[str(path)])


def test_missing_stream_and_unknown_topic(tmp_path, capsys):
    path = write_bag(tmp_path / "b", desired=False, extra_topic=True)
    rows, _, problems = analyze_bags([path])
    assert rows == []
    assert any("missing stream: no desired trajectory" in p for p in problems[str(path)])
    assert any("no matching streams" in p for p in problems[str(path)])
    assert analyze_main([str(path), "--out", str(tmp_path / "o")]) == 1
    out = capsys.readouterr().out
    assert "missing stream" in out and "Traceback" not in out


def test_truncated_bag(tmp_path):
    path = write_bag(tmp_path / "b", cycles=2)
    mcap = next(path.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    run = load_bag(path)
    assert run.truncated
    rows, _, problems = analyze_bags([path])
    assert any(p.startswith("truncated") for p in problems[str(path)])
    assert rows and rows[0]["rmse_l_hip_deg"] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("content", [b"", b"not a bag at all", b"\x89MCAP0\r\n" + bytes(7)])
def test_garbage_is_reported(tmp_path, content, capsys):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    assert analyze_main([str(path), "--out", str(tmp_path / "o"), "--no-figures"]) == 1
    assert "Traceback" not in capsys.readouterr().out
    rows, _, problems = analyze_bags([path])
    assert rows == [] and problems[str(path)]


def test_cli_outputs(tmp_path, capsys):
    path = write_bag(tmp_path / "b")
    assert analyze_main([str(path), "--out", str(tmp_path / "o")]) == 0
    for name in ("results.csv", "results.json", "summary.json", "table6.md", "table7.md",
                 "tracking_0_sampled_1000Hz.png", "error_cycle_0_sampled_1000Hz.png",
                 "joint_bars_sampled_1000Hz.png", "tradeoff_sampled_1000Hz.png"):
        assert (tmp_path / "o" / name).is_file(), name
    assert "| M01 (1.2 m/s) | PD |" in capsys.readouterr().out


def test_the_first_valid_reference_is_used_and_bad_ones_reported(tmp_path):
    good = encode_broadcast(REF, 0, 1, 100.0)
    for refs, bad_index in (([good, "not a reference"], 2), (["{broken", good], 1)):
        path = write_bag(tmp_path / f"b{bad_index}", references=refs)
        rows, _, problems = analyze_bags([path])
        assert rows and rows[0]["rmse_l_hip_deg"] == pytest.approx(1.0, abs=1e-9)
        assert any(f"reference {bad_index} of 2 on /gait_reference unreadable, ignored" in p
                   for p in problems[str(path)]), problems


def test_safe_torque_samples_counted_and_metrics_without_them(tmp_path):
    """States under the safe torque (frame_id "safe_torque", zero torque here): counted, and the
    commanded_* metrics leave them out (then every torque is TORQUE exactly)."""
    path = write_bag(tmp_path / "b", safe_states=range(300, 520))
    (r,), _, problems = analyze_bags([path])
    assert r["safe_torque_samples"] > 0
    assert any("under the safe torque" in p for p in problems[str(path)])
    assert r["torque_rms_nm"] < np.abs(TORQUE).mean() - 0.1           # zeros in the total ...
    assert r["commanded_torque_rms_nm"] == pytest.approx(np.abs(TORQUE).mean(), abs=1e-12)  # ... not here
    assert r["commanded_rmse_deg"] == pytest.approx(np.abs(OFFSET_DEG).mean(), abs=1e-9)
    (clean,), _, _ = analyze_bags([write_bag(tmp_path / "c")])
    assert clean["safe_torque_samples"] == 0 and clean["commanded_rmse_deg"] == clean["rmse_deg"]


def test_losses_are_reported(tmp_path):
    n = int(np.ceil(REF.period / 0.001 - 1e-9)) + 1
    events = [{"event": "finished", "t_s": 1.0, "steps": n - 1 + 4},     # 4 states more than recorded
              {"event": "recording", "t_s": 0.0, "topics": {"/joint_states": {"received": n, "lost": 4},
                                                           "/clock": {"received": 10, "lost": 0}}}]
    path = write_bag(tmp_path / "b", events=events)
    _, _, problems = analyze_bags([path])
    text = "\n".join(problems[str(path)])
    assert "the recorder lost 4 message(s) (publishers' sequence numbers): /joint_states 4" in text
    assert f"/joint_states: 4 of the {n + 4} states the plant published are not in the bag" in text


def test_cli_out_checked_before_any_bag_is_read(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert analyze_main([str(tmp_path / "no_bag"), "--out", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"exo-analyze: --out {tmp_path / 'file'}: expected a folder for the results, got an existing file"]


def test_estimate_per_cycle_from_a_bag(tmp_path):
    """exo_analysis.estimate: the law-state topic read by name, split at the run's cycles (the
    reference's period from phase 0), the first and last sample of each cycle; non-finite messages
    left out and reported; a bag without the topic has none."""
    from exo_analysis.estimate import load_estimate
    from exo_control.law_state import ADAPTIVE_STATE_NAMES

    bag = write_bag(tmp_path / "b", cycles=2)
    assert load_estimate(bag) is None
    settings = {"controller": "adaptive", "subject": "M01", "speed_m_s": 1.2, "mode": "lockstep",
                "control_rate_hz": 1000.0, "seed": 0}
    path = tmp_path / "e"
    with BagWriter(path, settings={**settings, "settings_json": json.dumps(settings)}) as w:
        ch_ref = w.add_topic("/gait_reference", "std_msgs/msg/String")
        w.write(ch_ref, encode_string(encode_broadcast(REF, 0, 2, 100.0)), 1)
        ch = w.add_topic("/exo_controller/law_state", "sensor_msgs/msg/JointState")
        n = int(np.ceil(2 * REF.period / 0.01 - 1e-9))
        for k in range(n):
            vals = np.arange(24) + k / 1000.0
            if k == 3:
                vals[0] = np.nan
            w.write(ch, encode_joint_state(k * 10_000_000, ADAPTIVE_STATE_NAMES, vals, frame_id="adaptive"), 20 + k)
    est = load_estimate(path)
    assert est.law == "adaptive" and est.names == ADAPTIVE_STATE_NAMES
    assert est.stamp_ns.size == n - 1 and any("non-finite" in p for p in est.problems)
    rows = est.per_cycle()
    T = REF.period
    last0 = int(np.ceil(T / 0.01 - 1e-9)) - 1          # the last 10 ms sample before T
    assert [(r["cycle"], r["point"]) for r in rows] == [(0, "start"), (0, "end"), (1, "start"), (1, "end")]
    assert rows[0]["l_D11"] == 0.0 and rows[1]["l_D11"] == pytest.approx(last0 / 1000.0)
    assert rows[2]["t_s"] == pytest.approx((last0 + 1) * 0.01) and rows[3]["r_J_ankle"] == pytest.approx(23 + (n - 1) / 1000)
    from exo_analysis.estimate import figure_estimate, write_cycles_csv

    assert write_cycles_csv([est], tmp_path / "c.csv").read_text().count("\n") == 5
    assert figure_estimate(est, tmp_path / "f.png").stat().st_size > 0


def test_law_state_sampler():
    """Published: every n-th answered state and the first after every start of the law."""
    from exo_control.law_state import LawStateSampler, state_names

    s = LawStateSampler(10)
    assert [k for k in range(1, 32) if s.due(k)] == [1, 11, 21, 31]
    s.restart()
    assert s.due(35) and not s.due(36) and s.due(41)
    assert state_names("adaptive")[:2] == ("l_D11", "l_D22") and len(state_names("adaptive")) == 24
    assert state_names("ct") == () and state_names("sliding_mode") == ()
