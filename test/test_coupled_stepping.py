"""The plant node's coupled plant (exo_sim.coupled_plant) without ROS: stepped period by period
under the same law it gives the offline coupled trial's states (exo_human.trial), the Stepper
drives it like the rigid plant, and the plant parameters refuse what it does not model."""

import numpy as np
import pytest

from exo_control.laws import make_law
from exo_dynamics import ExoModel
from exo_dynamics.errors import ExoError, ParameterError
from exo_gait_player.default import default_reference
from exo_human import CUFF_NAMES, CoupledPlant, HumanParams, run_trials
from exo_sim.coupled_plant import CoupledSteppedPlant, make_plant
from exo_sim.disturbances import Disturbances
from exo_sim.plant import initial_offsets_deg
from exo_sim.plant_params import PLANT
from exo_sim.stepping import Mode, SafeTorque, Stepper, SteppingSettings

MODEL = ExoModel.from_subject("M01")
REF = default_reference(1.2)


def _params(effort=0.0, knee_mm=0.0):
    p = HumanParams.load().with_misalignment_mm(knee=(0.0, knee_mm))
    from dataclasses import replace

    return replace(p, human_effort=effort)


def _stepped_run(plant, law, periods, offsets, engine="numpy"):
    sp = CoupledSteppedPlant(plant, REF, 1000.0, offsets, engine=engine)
    enc, hum, forces = [sp.qa], [sp.human_joint_state()[1]], [sp.cuff_loads().force]
    for k in range(periods):
        q_d, qd_d, qdd_d = REF.evaluate(sp.t)
        tau = law(sp.x[:, 6:12], sp.x[:, 18:24], q_d[None], qd_d[None], qdd_d[None])[0]
        assert sp.advance(tau)
        enc.append(sp.qa)
        hum.append(sp.human_joint_state()[1])
        forces.append(sp.cuff_loads().force)
    return sp, np.array(enc), np.array(hum), np.array(forces)


@pytest.mark.parametrize("effort,knee_mm,engine", [(0.0, 0.0, "numpy"), (0.5, 10.0, "numpy"),
                                                  (0.5, 10.0, "compiled")])
def test_stepped_coupled_plant_equals_offline_trial(effort, knee_mm, engine):
    """CT on the default cuffs (and with effort 0.5, 10 mm knee misalignment): the node's plant
    stepped one period at a time gives the offline (numpy) trial's encoder and human angles and
    cuff forces at every 100 Hz sample, to 1e-12 rad / 1e-9 N (numpy: the same operations in the
    same order; compiled, exo_human.compiled: 1e-9 rad / 1e-6 N, rounding in another order)."""
    tol_q, tol_f = (1e-12, 1e-9) if engine == "numpy" else (1e-9, 1e-6)
    plant = CoupledPlant(MODEL.subject, _params(effort, knee_mm), reference=REF.evaluate)
    law = make_law("ct", MODEL)
    off = initial_offsets_deg(3)
    duration = 0.2
    offline = run_trials(plant, law, REF, off[None], duration=duration).result
    sp, enc, hum, forces = _stepped_run(plant, make_law("ct", MODEL), 190, off, engine)
    idx = np.arange(0, 191, 10)
    np.testing.assert_allclose(enc[idx], offline.q_exo[0], rtol=0, atol=tol_q)
    np.testing.assert_allclose(hum[idx], offline.q_human[0], rtol=0, atol=tol_q)
    np.testing.assert_allclose(forces[idx], offline.cuff_force[0], rtol=0, atol=tol_f)
    assert np.abs(forces).max() > 1.0  # the cuffs are loaded: the comparison is not of zeros
    assert sp.engine == engine
    names, pos, vel, eff = sp.joint_state()
    assert names[1:7] == tuple(f"{j}" for j in names[1:7]) and len(pos) == 9
    assert sp.cuff_loads().force.shape == (len(CUFF_NAMES), 2)


def test_pd_on_default_cuffs_diverges_in_the_stepped_plant_as_offline():
    """The known finding: PD at 1 kHz diverges on the default cuffs; the stepped plant reports it
    (advance False, diverged_at_s) at the offline trial's time."""
    plant = CoupledPlant(MODEL.subject, HumanParams.load())
    law = make_law("pd", MODEL)
    off = initial_offsets_deg(3)
    offline = run_trials(plant, law, REF, off[None], duration=0.2).result
    assert offline.diverged[0]
    sp = CoupledSteppedPlant(plant, REF, 1000.0, off)
    for _ in range(200):
        q_d, qd_d, qdd_d = REF.evaluate(sp.t)
        if not sp.advance(law(sp.x[:, 6:12], sp.x[:, 18:24], q_d[None], qd_d[None], qdd_d[None])[0]):
            break
    assert sp.diverged and sp.diverged_at_s == pytest.approx(offline.diverged_at_s[0], abs=1e-12)


class _Sink:
    def __init__(self):
        self.states, self.events = [], []

    def state(self, stamp, names, position, velocity, effort, safe):
        self.states.append((stamp, position))

    def clock(self, stamp):
        pass

    def event(self, kind, t_s, **data):
        self.events.append(kind)


def test_stepper_drives_the_coupled_plant_like_the_rigid_one():
    """Lock-step hand-shake on the coupled plant: every answer applied once, the run ends done."""
    plant = make_plant("coupled", model=MODEL, desired=REF, rate=1000.0, max_dt=1e-3, offsets=np.zeros(6),
                       pelvis="held", coupled=CoupledPlant(MODEL.subject, HumanParams.load()))
    sink = _Sink()
    st = Stepper(plant, SteppingSettings(mode=Mode.LOCKSTEP, safe_torque=SafeTorque.DAMPING), sink, end_k=20)
    st.start(0.0)
    for k in range(20):
        st.on_command(st.stamp_ns(), np.zeros(6), 0.001 * k)
    assert st.finished and st.exit_code == 0 and st.stats.steps == 20 and len(sink.states) == 21


def test_coupled_plant_refuses_what_it_does_not_model():
    coupled = CoupledPlant(MODEL.subject, HumanParams.load())
    common = dict(model=MODEL, desired=REF, rate=1000.0, max_dt=1e-3, offsets=np.zeros(6), coupled=coupled)
    with pytest.raises(ParameterError, match="pelvis: expected 'held'"):
        make_plant("coupled", pelvis="prescribed", **common)
    with pytest.raises(ParameterError, match="torque_bandwidth_hz / armature_kg_m2"):
        make_plant("coupled", pelvis="held", actuator=Disturbances(torque_bandwidth_hz=50.0), **common)
    with pytest.raises(ParameterError, match="plant_model: expected one of"):
        make_plant("soft", pelvis="held", **common)


def test_plant_parameters_refuse_bad_coupled_values(tmp_path):
    """plant_model and human_file are checked with every other plant parameter (one line naming
    the parameter, the expected form and the value)."""
    errors = PLANT.errors({"plant_model": "soft"}, "plant.yaml")
    assert errors and "plant_model" in errors[0] and "'soft'" in errors[0]
    bad = tmp_path / "human.yaml"
    bad.write_text(open(HumanParams.load().source).read().replace("human_effort: 0.0", "human_effort: 1.5"))
    errors = PLANT.errors({"human_file": str(bad)}, "plant.yaml")
    assert errors and "human_file" in errors[0] and "human_effort" in errors[0] and "1.5" in errors[0]
    assert PLANT.errors({"human_file": str(tmp_path / "none.yaml")}, "plant.yaml")
    assert not PLANT.errors({"plant_model": "coupled", "human_file": ""}, "plant.yaml")
    assert not PLANT.errors({"human_step_ratio": 1.0}, "plant.yaml")
    assert PLANT.errors({"human_step_ratio": 3.0}, "plant.yaml")
    with pytest.raises(ExoError):
        HumanParams.load(bad)
