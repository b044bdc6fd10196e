"""Every bad exo-bringup input is one line naming the option or file, node and field, found
before any node starts (exit code 2, no traceback, no ROS domain taken)."""

from pathlib import Path

import pytest

from exo_bringup.bringup import main as bringup
from exo_bringup.nodes import NODES

BINARY = bytes(range(256)) * 8


def params(tmp_path, text, name="extra.yaml"):
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return str(p)


CASES = [
    # (id, args builder, expected fragments of the one line)
    ("negative gains", lambda t: ["--params-file", params(t, "exo_controller:\n  ros__parameters:\n"
                                                             "    kp: [-1.0, 300.0, 200.0, 400.0, 300.0, 200.0]\n")],
     ["extra.yaml: exo_controller.kp: expected 6 finite numbers > 0 and <= 100000 N m/rad", "got a value out of "
      "range -1.0 at l_hip (index 0) of [-1.0"]),
    ("wrong-length gains", lambda t: ["--params-file", params(t, "exo_controller:\n  ros__parameters:\n"
                                                                 "    kd: [40.0, 30.0]\n")],
     ["exo_controller.kd: expected 6 finite numbers > 0", "got 2 value(s) [40.0, 30.0]"]),
    ("integer gains", lambda t: ["--params-file", params(t, "exo_controller:\n  ros__parameters:\n"
                                                            "    kp: [400, 300, 200, 400, 300, 200]\n")],
     ["exo_controller.kp: expected a double array (write the numbers with a decimal point", "got integer array"]),
    ("unknown parameter", lambda t: ["--params-file", params(t, "plant_simulator:\n  ros__parameters:\n"
                                                                "    control_rate: 500.0\n")],
     ["plant_simulator.control_rate: expected one of the node's parameters", "got an unknown name"]),
    ("recorder's expected publishers", lambda t: ["--params-file", params(t, "recorder:\n  ros__parameters:\n"
                                                                            "    wait_for_publishers: [joint_states=1]\n")],
     ["extra.yaml: recorder.wait_for_publishers: expected entries '/topic=count', got 'joint_states=1'"]),
    ("wait for the recorder", lambda t: ["--params-file", params(t, "plant_simulator:\n  ros__parameters:\n"
                                                                    "    wait_for_recorder: yes please\n")],
     ["extra.yaml: plant_simulator.wait_for_recorder: expected a bool, got string 'yes please'"]),
    ("DDS threads pinned", lambda t: ["--params-file", params(t, "exo_controller:\n  ros__parameters:\n"
                                                                 "    rt_dds_affinity: sometimes\n")],
     ["extra.yaml: exo_controller.rt_dds_affinity: expected a bool, got string 'sometimes'"]),
    ("unknown node", lambda t: ["--params-file", params(t, "planter:\n  ros__parameters:\n    cycles: 2\n")],
     ["expected parameters of the nodes", "got a section 'planter'"]),
    ("bad value", lambda t: ["--params-file", params(t, "plant_simulator:\n  ros__parameters:\n"
                                                        "    safe_torque: brake\n")],
     ["plant_simulator.safe_torque: expected one of ['zero', 'damping'], got 'brake'"]),
    ("yaml syntax", lambda t: ["--params-file", params(t, "exo_controller:\n  ros__parameters: [\n")],
     ["extra.yaml: expected valid YAML, got a parse error"]),
    ("not a parameter file", lambda t: ["--params-file", params(t, "just a sentence\n")],
     ["extra.yaml: expected a mapping '<node>: ros__parameters: ...', got str"]),
    ("binary parameter file", lambda t: ["--params-file", params(t, BINARY)],
     ["extra.yaml: expected a readable UTF-8 parameter file"]),
    ("missing parameter file", lambda t: ["--params-file", str(t / "nope.yaml")],
     ["nope.yaml: expected a readable UTF-8 parameter file"]),
    ("wildcard unknown", lambda t: ["--params-file", params(t, "/**:\n  ros__parameters:\n    warp: 9.0\n")],
     ["/**.warp: expected a parameter of one of the nodes"]),
    ("missing trajectory", lambda t: ["--trajectory", str(t / "ref.json")], ["--trajectory", "ref.json"]),
    ("binary trajectory", lambda t: ["--trajectory", params(t, BINARY, "ref.json")], ["--trajectory", "ref.json"]),
    ("unknown subject", lambda t: ["--subject", "Z99"], ["--subject Z99", "expected"]),
    ("bag dir is a file", lambda t: ["--bag-dir", params(t, "x", "file")],
     ["--bag-dir", "expected a directory, got an existing file"]),
    ("control rate 0", lambda t: ["--control-rate", "0"],
     ["--control-rate: expected a finite number in (0, 20000] Hz", "got '0'"]),
    ("cycles 0", lambda t: ["--cycles", "0"], ["--cycles: expected an integer in [1, 1000]", "got '0'"]),
    ("negative seed", lambda t: ["--seed", "-1"], ["--seed: expected an integer in [0, 4294967295], got '-1'"]),
    ("absurd offsets", lambda t: ["--initial-offset-deg", "100", "0", "0", "0", "0", "0"],
     ["--initial-offset-deg: expected a finite number in (-90, 90) deg", "got '100'"]),
    ("speed", lambda t: ["--speed", "30"], ["--speed: expected a finite number in [0.1, 3] m/s, got '30'"]),
    ("timeout", lambda t: ["--timeout", "0"], ["--timeout: expected a finite number in (0, 86400] s, got '0'"]),
    ("controller mass scale", lambda t: ["--controller-mass-scale", "1", "0", "1"],
     ["--controller-mass-scale: expected a finite number in (0, 100]", "got '0'"]),
    ("controller random mismatch", lambda t: ["--controller-random-mismatch", "100"],
     ["--controller-random-mismatch: expected a finite number in [0, 100) %", "got '100'"]),
    ("controller mass error", lambda t: ["--controller-mass-error", "-1"],
     ["--controller-mass-error: expected a finite number in (-1, 10]", "got '-1'"]),
    ("velocity estimate cutoff", lambda t: ["--velocity-estimate", "-3"],
     ["--velocity-estimate: expected a low-pass cutoff > 0 Hz or inf (none), got -3.0"]),
    ("velocity estimate with velocity noise", lambda t: ["--velocity-estimate", "30", "--velocity-noise-sd", "0.1"],
     ["--velocity-noise-sd: expected 0 with --velocity-estimate", "got 0.1"]),
]


def test_velocity_estimate_reaches_the_controller_parameters():
    from exo_bringup.nodes import CONTROLLER, RunChoices, run_parameters

    ctrl = run_parameters(RunChoices(velocity_estimate_hz=30.0, control_rate_hz=500.0))[CONTROLLER.node]
    assert (ctrl["velocity_estimate"], ctrl["velocity_estimate_cutoff_hz"], ctrl["control_rate_hz"]) == (True, 30.0, 500.0)
    plain = run_parameters(RunChoices(velocity_estimate_hz=float("inf")))[CONTROLLER.node]
    assert plain["velocity_estimate"] and plain["velocity_estimate_cutoff_hz"] == 0.0   # 0: no low-pass
    assert "velocity_estimate" not in run_parameters(RunChoices())[CONTROLLER.node]
    for values in (ctrl, plain):
        assert not any(CONTROLLER[k].check(v) for k, v in values.items() if CONTROLLER[k].check), values


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_before_anything_starts(tmp_path, capsys, case):
    _, build, fragments = case
    args = build(tmp_path)
    if "--bag-dir" not in args:
        args += ["--bag-dir", str(tmp_path / "bags")]
    code = bringup(args + ["--no-analyze"])
    out = capsys.readouterr()
    assert code == 2, out
    lines = [x for x in out.err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("exo-bringup: "), out.err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert "Traceback" not in out.err and "ROS_DOMAIN_ID" not in out.out  # nothing started
    assert not (tmp_path / "bags").exists()


def test_the_shipped_configuration_is_valid_and_matches_the_tables():
    """config/<node>.yaml holds exactly the node's parameters (no typo, no missing one), valid."""
    from exo_bringup.params_files import params_file
    from exo_ros_common.params import read_parameter_file

    for table in NODES:
        sections = read_parameter_file(params_file(table.params_file))
        assert list(sections) == [table.node]
        values = sections[table.node]
        assert table.errors(values, table.params_file) == []
        declared = set(table.names) - {"initial_offset_deg", "settings_json"}  # optional; set by exo-bringup
        assert set(values) - {"use_sim_time"} == declared, table.node
        for name, v in values.items():
            if name in table.names and table[name].default is not None:
                assert type(v) is type(table[name].default), (table.node, name)


def test_controller_defaults_are_the_papers_table2():
    from exo_control.controller_params import CONTROLLER, TABLE2_KD, TABLE2_KP
    from exo_control.gains import Gains

    from exo_bringup.params_files import params_file

    g = Gains.default()
    assert g.kp.tolist() == TABLE2_KP == CONTROLLER["kp"].default
    assert g.kd.tolist() == TABLE2_KD == CONTROLLER["kd"].default
    shipped = Gains.from_yaml(params_file(CONTROLLER.params_file))  # the node's parameter file
    assert shipped.kp.tolist() == TABLE2_KP and shipped.kd.tolist() == TABLE2_KD
    assert shipped.torque_limit.tolist() == g.torque_limit.tolist() == [0.0] * 6


def test_node_parameter_files_are_found_in_the_checkout_or_the_override(tmp_path, monkeypatch):
    from exo_bringup.params_files import params_file, params_file_candidates
    from exo_dynamics.errors import ConfigFileError

    monkeypatch.delenv("EXO_CONFIG_DIR", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)  # the editable venv: no ament share
    repo = Path(__file__).resolve().parents[1]
    assert params_file("plant.yaml") == repo / "config" / "plant.yaml"
    (tmp_path / "plant.yaml").write_text("exo_plant:\n  ros__parameters: {}\n")
    monkeypatch.setenv("EXO_CONFIG_DIR", str(tmp_path))
    assert params_file("plant.yaml") == tmp_path / "plant.yaml"
    assert params_file("controller.yaml") == repo / "config" / "controller.yaml"
    assert params_file_candidates("x.yaml")[0] == tmp_path / "x.yaml"
    with pytest.raises(ConfigFileError, match=r"^nothing\.yaml: expected a node parameter file .*got none$"):
        params_file("nothing.yaml")



def test_model_mismatch_reaches_the_controller_parameters():
    from exo_bringup.nodes import CONTROLLER, RunChoices, run_parameters

    ctrl = run_parameters(RunChoices(controller_mass_error=0.1, controller_inertia_scale=(1.0, 1.0, 1.5),
                                     controller_random_mismatch_percent=20.0, controller_mismatch_seed=3))[CONTROLLER.node]
    assert ctrl["controller_mass_error"] == 0.1 and ctrl["controller_inertia_scale"] == [1.0, 1.0, 1.5]
    assert ctrl["controller_random_mismatch_percent"] == 20.0 and ctrl["controller_mismatch_seed"] == 3
    assert "controller_mass_scale" not in ctrl
    assert not any(CONTROLLER[k].check(v) for k, v in ctrl.items() if CONTROLLER[k].check)
    assert not any(k.startswith("controller_") and k != "controller" for k in run_parameters(RunChoices())[CONTROLLER.node])


def test_the_recorder_waits_for_every_stream_it_records_and_only_those():
    """exo-bringup's recorder waits for one publisher of each stream (exo_bag.ready), and the
    plant and the player wait for its ready; a parameter file that records fewer topics leaves
    the recorder waiting for those only (it refuses to wait for a topic it does not record)."""
    from exo_bringup.bringup import _only_recorded
    from exo_bringup.nodes import PLANT, PLAYER, RECORDER, RunChoices, run_parameters

    p = run_parameters(RunChoices())
    assert p[PLANT.node]["wait_for_recorder"] and p[PLAYER.node]["wait_for_recorder"]
    waited = {w.partition("=")[0] for w in p[RECORDER.node]["wait_for_publishers"]}
    streams = {t for t in (e.partition("=")[0] for e in RECORDER["topics"].default)
               if t not in ("/exo_sim/events", "/parameter_events")}
    assert waited == streams
    coupled = run_parameters(RunChoices(plant_model="coupled"))[RECORDER.node]
    assert {w.partition("=")[0] for w in coupled["wait_for_publishers"]} == \
        {e.partition("=")[0] for e in coupled["topics"]} - {"/exo_sim/events", "/parameter_events"}
    fewer = {"config/recorder.yaml": {RECORDER.node: {"topics": RECORDER["topics"].default}},
             "extra.yaml": {RECORDER.node: {"topics": ["/joint_states=sensor_msgs/msg/JointState"]}}}
    rec = dict(p[RECORDER.node])
    _only_recorded(rec, fewer)
    assert rec["wait_for_publishers"] == ["/joint_states=1"]
    rec = dict(p[RECORDER.node])
    _only_recorded(rec, {"extra.yaml": {RECORDER.node: {"topics": ["/parameter_events=rcl_interfaces/msg/"
                                                                   "ParameterEvent"]}}})
    assert rec["wait_for_publishers"] == [""]  # ROS's spelling of an empty list
    assert not RECORDER.errors({k: v for k, v in p[RECORDER.node].items() if k != "use_sim_time"}, "run")


def test_the_composed_real_time_process_leaves_its_dds_threads_unpinned():
    """rt_dds_affinity (exo_ros_common.realtime): true by default (the four-process graph, ros2 run),
    false for both nodes of exo-bringup's composed real-time process, whose loop does not cross DDS."""
    from exo_bringup.nodes import CONTROLLER, PLANT, RunChoices, run_parameters

    assert PLANT["rt_dds_affinity"].default is True and CONTROLLER["rt_dds_affinity"].default is True
    composed = run_parameters(RunChoices(mode="realtime", compose=True))
    assert composed[PLANT.node]["rt_dds_affinity"] is False and composed[CONTROLLER.node]["rt_dds_affinity"] is False
    for c in (RunChoices(mode="realtime", compose=False), RunChoices(mode="lockstep", compose=True)):
        p = run_parameters(c)
        assert "rt_dds_affinity" not in p[PLANT.node] and "rt_dds_affinity" not in p[CONTROLLER.node]
