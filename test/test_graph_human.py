"""The coupled plant in the node graph (``exo-bringup --plant-model coupled``, issue #23): a
lock-step run equals the offline coupled trial (exo_human.run_trials), the human's joint states
and every cuff's WrenchStamped are recorded with every state and read back by the standard
ROS 2 reader, exo-analyze reports them, divergence is reported as such; bad values are refused
before any node starts. Synchronisation: exo-bringup's own (the plant steps on observed answers)."""

from dataclasses import replace

import numpy as np
import pytest
import yaml

from exo_bringup.bringup import main as bringup
from exo_control.laws import make_law
from exo_dynamics import ExoModel
from exo_dynamics.joints import JOINT_NAMES
from exo_gait_player.default import default_reference
from exo_human import CUFF_NAMES, CoupledPlant, HumanParams, run_trials
from exo_ros_common.topics import CUFFS, HUMAN_STATE, cuff_frame, cuff_topic
from exo_sim.plant import initial_offsets_deg

pytestmark = pytest.mark.ros

SPEED, SEED = 1.2, 3
MODEL = ExoModel.from_subject("M01")
REF = default_reference(SPEED)


def _human_params() -> HumanParams:
    """Not the defaults: the wearer helps (effort 0.5) and the knee axis sits 10 mm off."""
    return replace(HumanParams.load().with_misalignment_mm(knee=(0.0, 10.0)), human_effort=0.5)


def _human_file(path):
    path.write_text(yaml.safe_dump(_human_params().to_dict()))
    return path


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One bringup call: PD then CT on the coupled plant with _human_params, exact reference."""
    from exo_ros_common.domain import allocate_domain, release_domain

    out = tmp_path_factory.mktemp("coupled_bags")
    hfile = _human_file(out / "human.yaml")
    domain = allocate_domain()
    try:
        code = bringup(["--controller", "pd", "ct", "--subject", "M01", "--speed", str(SPEED), "--seed", str(SEED),
                        "--plant-model", "coupled", "--human-file", str(hfile), "--reference-mode", "exact",
                        "--bag-dir", str(out / "bags"), "--domain-id", str(domain), "--no-analyze"])
    finally:
        release_domain(domain)
    bags = {p.name.rsplit("_", 1)[-1]: p for p in (out / "bags").iterdir() if p.is_dir()}
    return code, bags


def _offline(law: str):
    plant = CoupledPlant(MODEL.subject, _human_params(), reference=REF.evaluate)
    return run_trials(plant, make_law(law, MODEL), REF, initial_offsets_deg(SEED)[None])


def test_coupled_graph_equals_offline_trial(run):
    """CT: per-joint human and exoskeleton RMSE and every cuff's normal / tangential RMS and peak
    from the bag = the offline trial's to 1e-6 deg and 1e-6 N (the same RK4 steps; measured
    agreement 1e-13)."""
    from exo_analysis.interaction import analyze_interaction

    code, bags = run
    assert sorted(bags) == ["ct", "pd"]
    problems = []
    rows, trace = analyze_interaction(bags["ct"], problems)
    assert len(rows) == 1 and not rows[0].diverged and trace is not None, problems
    off = _offline("ct").metrics
    r = rows[0]
    for j, name in enumerate(JOINT_NAMES):
        assert r.per_joint[f"{name}_human_rmse_deg"] == pytest.approx(off.human_rmse_deg[0, j], abs=1e-6)
        assert r.per_joint[f"{name}_exo_rmse_deg"] == pytest.approx(off.exo_rmse_deg[0, j], abs=1e-6)
    for i, cuff in enumerate(CUFF_NAMES):
        for metric in ("normal_rms_n", "normal_peak_n", "tangential_rms_n", "tangential_peak_n"):
            assert r.cuffs[f"{cuff}_{metric}"] == pytest.approx(getattr(off, metric)[0, i], abs=1e-6), (cuff, metric)
    assert max(r.cuffs[f"{c}_normal_peak_n"] for c in CUFF_NAMES) > 5.0  # loaded cuffs: not a comparison of zeros
    assert r.human_rmse_deg != pytest.approx(r.exo_rmse_deg, abs=1e-3)  # two different chains


def test_pd_divergence_on_compliant_cuffs_is_reported_as_such(run):
    """PD at 1 kHz diverges on the default compliant cuffs offline; the graph run ends with the
    plant's diverged event at the offline time, exo-bringup exits 3, and the interaction row
    says diverged (no numbers)."""
    from exo_analysis.interaction import analyze_interaction
    from exo_analysis.analysis import load_bag

    code, bags = run
    offline = _offline("pd").result
    assert offline.diverged[0]
    assert code == 3
    events = load_bag(bags["pd"]).events
    div = [e for e in events if e.get("event") == "diverged"]
    assert len(div) == 1 and div[0]["diverged_at_s"] == pytest.approx(offline.diverged_at_s[0], abs=1e-9)
    rows, _ = analyze_interaction(bags["pd"])
    assert rows and rows[0].diverged and rows[0].human_rmse_deg is None and not rows[0].cuffs


def test_human_topics_recorded_with_every_state_and_readable_by_ros2_readers(run):
    """Every state has its human joint state and six cuff wrenches with the same stamp; mcap_ros2
    decodes the wrenches to exo_bag's values; frame ids and names as documented; /joint_states
    still carries the exoskeleton's encoders (the offline trial's q_exo at the 100 Hz samples)."""
    from mcap_ros2.reader import read_ros2_messages

    from exo_bag.cdr import decode_wrench_stamped
    from exo_bag.reader import read_bag

    _, bags = run
    bag = read_bag(bags["ct"], ["/joint_states", HUMAN_STATE], raw_topics=[cuff_topic(c) for c in CUFFS])
    states = bag.topics["/joint_states"]
    human = bag.topics[HUMAN_STATE]
    assert tuple(human.names) == JOINT_NAMES
    np.testing.assert_array_equal(np.sort(human.stamp_ns), np.sort(states.stamp_ns))
    for c in CUFFS:
        raw = bag.raw[cuff_topic(c)]
        decoded = [decode_wrench_stamped(d) for _, d in raw]
        assert sorted(w.stamp_ns for w in decoded) == sorted(states.stamp_ns.tolist())
        assert {w.frame_id for w in decoded} == {cuff_frame(c)}
    mcap = next(bags["ct"].glob("*.mcap"))
    seen = 0
    ours = {(w.stamp_ns, w.frame_id): w for w in (decode_wrench_stamped(d) for c in CUFFS
                                                 for _, d in bag.raw[cuff_topic(c)])}
    for m in read_ros2_messages(str(mcap), topics=[cuff_topic("l_shank"), cuff_topic("r_foot")]):
        msg = m.ros_msg
        key = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, msg.header.frame_id)
        w = ours[key]
        assert [msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z] == w.force.tolist()
        assert [msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z] == w.torque.tolist()
        seen += 1
    assert seen == 2 * states.count
    res = _offline("ct").result
    names = list(states.names)
    idx = [names.index(j) for j in JOINT_NAMES]
    by_stamp = dict(zip(states.stamp_ns.tolist(), states.position[:, idx]))
    epoch = int(min(states.stamp_ns))
    enc = np.array([by_stamp[epoch + int(round(t * 1e9))] for t in res.t])
    np.testing.assert_allclose(enc, res.q_exo[0], rtol=0, atol=1e-9)


def test_exo_analyze_reports_interaction(run, tmp_path):
    """exo-analyze on the coupled bags writes the interaction table, CSV and one figure per bag."""
    from exo_analysis.cli import main as analyze

    _, bags = run
    out = tmp_path / "analysis"
    assert analyze([str(bags["pd"]), str(bags["ct"]), "--out", str(out)]) == 0
    text = (out / "interaction.md").read_text()
    assert "| ct | 0 |" in text and "| pd | 0 | diverged" in text
    header = (out / "interaction.csv").read_text().splitlines()[0].split(",")
    for c in CUFFS:
        assert f"{c}_normal_rms_n" in header and f"{c}_tangential_peak_n" in header
    assert "human_rmse_deg" in header and "exo_rmse_deg" in header
    assert (out / "interaction_0.png").stat().st_size > 0 and (out / "interaction_1.png").stat().st_size > 0


def test_bad_coupled_values_are_refused_before_any_node_starts(tmp_path, capsys):
    """A human file with a value out of its range, and options the coupled plant does not model:
    exo-bringup exits 2 with one line naming the option / field, the expectation and the value."""
    bad = tmp_path / "human.yaml"
    d = _human_params().to_dict()
    d["cuffs"]["shank"]["normal_stiffness_n_per_m"] = 1e6
    bad.write_text(yaml.safe_dump(d))
    common = ["--controller", "ct", "--bag-dir", str(tmp_path / "bags"), "--no-analyze"]
    assert bringup([*common, "--plant-model", "coupled", "--human-file", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "human_file" in err[0] and "normal_stiffness_n_per_m" in err[0] and "1000000" in err[0]
    assert bringup([*common, "--plant-model", "coupled", "--pelvis", "prescribed"]) == 2
    assert "--pelvis: expected held with --plant-model coupled" in capsys.readouterr().err
    assert bringup([*common, "--human-file", str(bad)]) == 2
    assert "--human-file: expected only with --plant-model coupled" in capsys.readouterr().err
    assert not (tmp_path / "bags").exists() or not any((tmp_path / "bags").iterdir())


def test_rigid_stays_the_default():
    """Without --plant-model the plant is the paper's rigid model and nothing extra is recorded."""
    from exo_bringup.nodes import RunChoices, run_parameters
    from exo_sim.plant_params import PLANT

    assert PLANT["plant_model"].default == "rigid"
    params = run_parameters(RunChoices())
    assert "plant_model" not in params["plant_simulator"] and "topics" not in params["recorder"]
    coupled = run_parameters(RunChoices(plant_model="coupled"))
    assert coupled["plant_simulator"]["plant_model"] == "coupled"
    assert f"{HUMAN_STATE}=sensor_msgs/msg/JointState" in coupled["recorder"]["topics"]
    assert all(f"{cuff_topic(c)}=1" in coupled["plant_simulator"]["wait_for_topics"] for c in CUFFS)
    assert CUFFS == CUFF_NAMES
