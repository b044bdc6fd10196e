"""The control laws (exo_control): known answers, the exact-model identity of CT, bad input."""

import numpy as np
import pytest

from exo_control import Gains, make_law
from exo_control.gains import read_ros_parameters
from exo_dynamics import ConfigFileError, ExoModel, NonFiniteError, ParameterError, ShapeError

KP = np.array([400, 300, 200, 400, 300, 200.0])
KD = np.array([40, 30, 20, 40, 30, 20.0])


@pytest.fixture(scope="module")
def model():
    return ExoModel.from_subject("M01")


def states(rng, n=50):
    qa = rng.uniform(-2, 2, (n, 6))
    return qa, rng.normal(size=(n, 6)), qa + rng.normal(scale=0.1, size=(n, 6)), \
        rng.normal(size=(n, 6)), rng.normal(scale=5, size=(n, 6))


def test_default_gains_are_table_2():
    g = Gains.default()
    np.testing.assert_array_equal(g.kp, KP)
    np.testing.assert_array_equal(g.kd, KD)
    assert not g.saturated
    # The paper says Kd = 2 sqrt(Kp) (critically damped), but its Table 2 satisfies that at the
    # hip only: damping ratio Kd / (2 sqrt(Kp)) = 1 (hip), 0.866 (knee), 0.707 (ankle).
    np.testing.assert_allclose(g.kd / (2 * np.sqrt(g.kp)), [1, 0.8660254, 0.7071068] * 2, rtol=1e-6)


def test_pd_and_pd_g_known_answers(model, rng):
    qa, qda, q_d, qd_d, qdd_d = states(rng)
    tau_pd = make_law("pd", model)(qa, qda, q_d, qd_d, qdd_d)
    np.testing.assert_allclose(tau_pd, KP * (q_d - qa) + KD * (qd_d - qda), rtol=1e-14)
    tau_pdg = make_law("pd_g", model)(qa, qda, q_d, qd_d, qdd_d)
    q = np.zeros((len(qa), 9))
    q[:, 0] = np.pi / 2
    q[:, 1:7] = qa
    np.testing.assert_allclose(tau_pdg - tau_pd, model.gravity(q)[:, 1:7], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("pelvis", [None, np.array([0.3, -1.2])])
def test_computed_torque_linearises_the_exact_model(model, rng, pelvis):
    """Plant under CT: qdd = qdd_d + Kp e + Kd ed exactly, so e'' + Kd e' + Kp e = 0."""
    qa, qda, q_d, qd_d, qdd_d = states(rng)
    tau = make_law("ct", model)(qa, qda, q_d, qd_d, qdd_d, pelvis)
    qdd = model.leg_dynamics().forward(qa, qda, tau, pelvis)
    np.testing.assert_allclose(qdd, qdd_d + KP * (q_d - qa) + KD * (qd_d - qda), rtol=0, atol=1e-9)
    # and it is the full model's active inverse dynamics
    q = np.zeros((len(qa), 9))
    q[:, 0] = np.pi / 2
    q[:, 1:7] = qa
    qd = np.zeros_like(q)
    qd[:, 1:7] = qda
    qdd_b = None if pelvis is None else np.tile([0.0, *pelvis], (len(qa), 1))
    np.testing.assert_allclose(tau, model.active_inverse_dynamics(q, qd, qdd, qdd_b), atol=1e-9)


def test_controller_holds_its_own_model(model, rng):
    qa, qda, q_d, qd_d, qdd_d = states(rng)
    other = ExoModel.from_subject("P01")
    t_exact = make_law("ct", model)(qa, qda, q_d, qd_d, qdd_d)
    t_other = make_law("ct", other)(qa, qda, q_d, qd_d, qdd_d)
    assert np.abs(t_exact - t_other).max() > 1.0
    np.testing.assert_allclose(t_other, other.leg_dynamics().inverse(
        qa, qda, qdd_d + KP * (q_d - qa) + KD * (qd_d - qda)), atol=1e-10)


def test_single_state(model, rng):
    qa, qda, q_d, qd_d, qdd_d = states(rng, 3)
    law = make_law("ct", model)
    batch = law(qa, qda, q_d, qd_d, qdd_d)
    for k in range(3):
        np.testing.assert_allclose(law(qa[k], qda[k], q_d[k], qd_d[k], qdd_d[k]), batch[k], atol=1e-12)


def test_saturation(model, rng):
    qa, qda, q_d, qd_d, qdd_d = states(rng)
    lim = np.array([5, 4, 3, 5, 4, 0.0])  # 0: no limit on the right ankle
    law = make_law("pd", model, Gains(KP, KD, lim))
    tau = law(qa, qda, q_d, qd_d, qdd_d)
    free = make_law("pd", model)(qa, qda, q_d, qd_d, qdd_d)
    assert (np.abs(tau[:, :5]) <= lim[:5] + 1e-12).all()
    np.testing.assert_array_equal(tau[:, 5], free[:, 5])
    np.testing.assert_array_equal(tau, np.clip(free, -np.where(lim > 0, lim, np.inf), np.where(lim > 0, lim, np.inf)))


@pytest.mark.parametrize("which", range(5))
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_raises(model, rng, which, bad):
    args = list(states(rng, 4))
    args[which] = args[which].copy()
    args[which][2, 3] = bad
    name = ["q", "qd", "q_d", "qd_d", "qdd_d"][which]
    with pytest.raises(NonFiniteError, match=rf"{name}: expected finite values, got .* at index \(2, 3\)"):
        make_law("ct", model)(*args)


def test_law_never_returns_non_finite(model):
    """A finite but absurd state (1e307 rad/s) makes the torque overflow: an error, not inf."""
    qa = np.zeros(6)
    qda = np.full(6, 1e307)
    for name in ("pd", "ct"):
        with pytest.raises(NonFiniteError, match=f"tau: expected finite torques from the {name} law"):
            make_law(name, model)(qa, qda, qa, np.zeros(6), np.zeros(6))


def test_bad_input(model, rng):
    qa, qda, q_d, qd_d, qdd_d = states(rng, 4)
    with pytest.raises(ParameterError, match=r"controller: expected one of \('pd', 'pd_g', 'ct', 'adaptive', 'sliding_mode'\), got 'lqr'"):
        make_law("lqr", model)
    with pytest.raises(ShapeError, match=r"qd: expected shape \(4, 6\), got \(3, 6\)"):
        make_law("pd", model)(qa, qda[:3], q_d, qd_d)
    with pytest.raises(ParameterError, match="qdd_d: expected the desired acceleration"):
        make_law("ct", model)(qa, qda, q_d, qd_d)


def test_gains_file_errors(tmp_path):
    p = tmp_path / "g.yaml"
    p.write_text("exo_controller:\n  ros__parameters:\n    kp: [1, 2, 3]\n    kd: [1, 1, 1, 1, 1, 1]\n")
    with pytest.raises(ParameterError, match=r"kp: expected 6 numbers in joint order .* got shape \(3,\)"):
        Gains.from_yaml(p)
    p.write_text("exo_controller:\n  ros__parameters:\n    kp: [1, 2, 3, 4, 5, -6]\n    kd: [1, 1, 1, 1, 1, 1]\n")
    with pytest.raises(ParameterError, match=r"kp: expected values finite, > 0 and <= 100000, got -6.0 at r_ankle of \[1.0, 2.0"):
        Gains.from_yaml(p)
    p.write_text("other_node:\n  ros__parameters: {}\n")
    with pytest.raises(ConfigFileError, match=r"expected 'exo_controller: ros__parameters:'"):
        Gains.from_yaml(p)
    p.write_text("exo_controller: [unclosed\n")
    with pytest.raises(ConfigFileError, match="expected valid YAML"):
        read_ros_parameters(p, "exo_controller")
    p.write_text("exo_controller:\n  ros__parameters:\n    kd: [1, 1, 1, 1, 1, 1]\n")
    with pytest.raises(ConfigFileError, match=r"missing \['kp'\]"):
        Gains.from_yaml(p)


@pytest.mark.parametrize("pelvis", [None, np.array([0.3, -1.2])])
def test_parts_feedforward_and_feedback(model, rng, pelvis):
    """Feed-forward = the law with zero error; feedback = the rest, each on its own path:
    PD 0 + Kp e + Kd ed; PD+G G + (Kp e + Kd ed); CT M qdd_d + C qd + G + M_ab qdd_b and
    M_aa (Kp e + Kd ed), built here from the full model's 9 x 9 mass matrix."""
    qa, qda, q_d, qd_d, qdd_d = states(rng)
    legs = model.leg_dynamics()
    e, ed = q_d - qa, qd_d - qda
    q = np.zeros((len(qa), 9))
    q[:, 0] = np.pi / 2
    q[:, 1:7] = qa
    M = model.mass_matrix(q)[:, 1:7, 1:7]
    want = {"pd": (np.zeros_like(qa), KP * e + KD * ed),
            "pd_g": (model.gravity(q)[:, 1:7], KP * e + KD * ed),
            "ct": (legs.inverse(qa, qda, qdd_d, pelvis), np.einsum("nij,nj->ni", M, KP * e + KD * ed))}
    for name, (ff, fb) in want.items():
        law = make_law(name, model)
        p = law.parts(qa, qda, q_d, qd_d, qdd_d, pelvis)
        np.testing.assert_array_equal(p.total, law(qa, qda, q_d, qd_d, qdd_d, pelvis))
        np.testing.assert_allclose(p.feedforward, ff, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(p.feedback, fb, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(p.feedforward + p.feedback, p.total, rtol=1e-12, atol=1e-10)
        one = law.parts(qa[0], qda[0], q_d[0], qd_d[0], qdd_d[0], pelvis)
        for a, b in zip(one, p):
            np.testing.assert_allclose(a, b[0], rtol=1e-12, atol=1e-10)


def test_parts_with_saturation_count_the_clipping_as_feedback(model, rng):
    qa, qda, q_d, qd_d, qdd_d = states(rng)
    law = make_law("ct", model, Gains(KP, KD, np.full(6, 5.0)))
    p = law.parts(qa, qda, q_d, qd_d, qdd_d)
    assert (np.abs(p.total) <= 5.0 + 1e-12).all()
    np.testing.assert_allclose(p.feedforward + p.feedback, p.total, atol=1e-12)


def test_gravity_sign(model, rng):
    qa, qda, q_d, qd_d, qdd_d = states(rng)
    plus = make_law("pd_g", model)
    minus = make_law("pd_g", model, gravity_sign=-1)
    assert plus.gravity_sign == 1.0 and minus.gravity_sign == -1.0
    g = model.leg_dynamics().gravity(qa)
    np.testing.assert_allclose(minus(qa, qda, q_d, qd_d) - plus(qa, qda, q_d, qd_d), -2 * g, atol=1e-12)
    np.testing.assert_allclose(minus.parts(qa, qda, q_d, qd_d).feedforward, -g, atol=1e-12)
    for bad in (0, 2, 0.5, True):
        with pytest.raises(ParameterError, match=rf"pd_g_gravity_sign: expected \+1 or -1, got {bad!r}"):
            make_law("pd_g", model, gravity_sign=bad)


# --------------------------------------------------------------------------- the one definition
from exo_control.laws import LAW_NAMES, LAWS, PIDIntegral  # noqa: E402
from exo_control.laws.reference import make_reference_law  # noqa: E402
from exo_control.laws.registry import code_of, dispatch, torque_rows  # noqa: E402


@pytest.mark.parametrize("limit", [0.0, 15.0])
@pytest.mark.parametrize("pelvis", [None, "one", "rows"])
@pytest.mark.parametrize("name,sign", [("pd", 1), ("pd_g", 1), ("pd_g", -1), ("ct", 1)])
def test_one_definition_equals_the_numpy_reference(rng, name, sign, limit, pelvis):
    """The compiled law (every caller's) against the independent numpy laws
    (exo_control.laws.reference), at seeded random states, other model than the plant's, with
    and without a torque limit and a prescribed pelvis: total, feed-forward and feedback to
    1e-12 (relative to the torque's size), batch and one state."""
    ctrl = ExoModel.from_subject("P02")
    qa, qda, q_d, qd_d, qdd_d = states(rng, 64)
    pel = {None: None, "one": np.array([0.4, -2.1]), "rows": rng.normal(size=(64, 2))}[pelvis]
    gains = Gains(KP, KD, np.full(6, limit))
    new = make_law(name, ctrl, gains, gravity_sign=sign)
    ref = make_reference_law(name, ctrl, gains, gravity_sign=sign)
    a = new.parts(qa, qda, q_d, qd_d, qdd_d, pel)
    b = ref.parts(qa, qda, q_d, qd_d, qdd_d, pel)
    if limit:
        assert (np.abs(b.total) >= limit).any()  # the limit acts
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(y).max()))
    np.testing.assert_allclose(new(qa, qda, q_d, qd_d, qdd_d, pel), b.total, rtol=0,
                               atol=1e-12 * max(1.0, np.abs(b.total).max()))
    for k in (0, 17):
        pk = pel if pelvis != "rows" else pel[k]
        one = new.torque(new.initial_state(), 0.0, qa[k], qda[k], q_d[k], qd_d[k], qdd_d[k], pk)
        want = ref.parts(qa[k], qda[k], q_d[k], qd_d[k], qdd_d[k], pk)
        for x, y in zip(one[:3], want):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(y).max()))
        assert one.state.shape == (0,)


def test_registry_codes_and_dispatch_agree_with_each_law(rng):
    """A law's code is its place in LAWS, and the compiled dispatch of that code runs that law's
    own torque (so the engine and the node call the same function)."""
    assert [c.name for c in LAWS] == ["pd", "pd_g", "ct", "pid", "adaptive", "sliding_mode"]
    model = ExoModel.from_subject("M01")
    qa, qda, q_d, qd_d, qdd_d = states(rng, 1)
    u = np.concatenate([qa[0], qda[0], q_d[0], qd_d[0], qdd_d[0], [0.2, -0.7]])
    for i, cls in enumerate(LAWS):
        law = make_law(cls.name, model) if cls.name in LAW_NAMES else cls(Gains.default(), model.leg_dynamics())
        assert code_of(cls) == law.code == i
        p = law.params()
        via, own = np.empty((4, 6)), np.empty((4, 6))
        x = rng.normal(size=law.state_size)
        xv, xo = np.empty(law.state_size), np.empty(law.state_size)
        dispatch(i, p, x, 0.0, 1e-3, u, True, via, xv)
        type(law).kernel(p, x, 0.0, 1e-3, u, True, own, xo)
        np.testing.assert_array_equal(via[:3], own[:3])
        np.testing.assert_array_equal(xv, xo)
    with pytest.raises(ParameterError, match="law: expected a registered law"):
        code_of(dict)


def test_params_layout_and_rows():
    """The parameter vector: the model row, Kp, Kd, the limit, then the law's own (PD+G's sign);
    per-row models give per-row vectors."""
    from exo_control.laws.base import P_KD, P_KP, P_LAW, P_LIM
    from exo_dynamics.compiled import param_rows
    from exo_dynamics.legs import LegDynamics

    m1, m2 = ExoModel.from_subject("M01"), ExoModel.from_subject("P03")
    law = make_law("pd_g", m1, Gains(KP, KD, np.full(6, 9.0)), gravity_sign=-1)
    p = law.params()
    np.testing.assert_array_equal(p[:P_KP], param_rows(m1.leg_dynamics(), 1)[0])
    np.testing.assert_array_equal(p[P_KP:P_KD], KP)
    np.testing.assert_array_equal(p[P_KD:P_LIM], KD)
    np.testing.assert_array_equal(p[P_LIM:P_LAW], 9.0)
    assert p[P_LAW] == -1.0 and p.shape == (P_LAW + 1,)
    rows = make_law("ct", LegDynamics.stack([m1, m2], [2, 1])).params(3)
    assert rows.shape == (3, P_LAW)
    np.testing.assert_array_equal(rows[2, :P_KP], param_rows(m2.leg_dynamics(), 1)[0])
    np.testing.assert_array_equal(rows[0], rows[1])


def test_a_law_with_state_carries_it(rng):
    """PIDIntegral (the registered stateful law): tau = Kp e + Kd ed + Ki z with the state z given,
    next state z + dt e, batch and one state alike; the torque limit clips the total; the
    feedback is the whole torque."""
    model = ExoModel.from_subject("M01")
    ki = np.array([50, 40, 30, 50, 40, 30.0])
    law = PIDIntegral(Gains(KP, KD), model.leg_dynamics(), ki=tuple(ki))
    qa, qda, q_d, qd_d, qdd_d = states(rng, 8)
    z = rng.normal(size=(8, 6))
    out = law.torque(z, 0.3, qa, qda, q_d, qd_d, qdd_d, dt=1e-3)
    e, ed = q_d - qa, qd_d - qda
    np.testing.assert_allclose(out.tau, KP * e + KD * ed + ki * z, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(out.state, z + 1e-3 * e, rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(out.feedforward, 0.0)
    np.testing.assert_array_equal(out.feedback, out.tau)
    one = law.torque(z[3], 0.3, qa[3], qda[3], q_d[3], qd_d[3], qdd_d[3], dt=1e-3)
    np.testing.assert_array_equal(one.tau, out.tau[3])
    np.testing.assert_array_equal(one.state, out.state[3])
    assert law.initial_state().shape == (6,) and law.initial_state(8).shape == (8, 6)
    capped = PIDIntegral(Gains(KP, KD, np.full(6, 3.0)), model.leg_dynamics(), ki=tuple(ki))
    assert (np.abs(capped.torque(z, 0.0, qa, qda, q_d, qd_d, dt=1e-3).tau) <= 3.0).all()
    with pytest.raises(ParameterError, match="ki: expected 6 finite gains"):
        PIDIntegral(Gains(KP, KD), model.leg_dynamics(), ki=(1.0, -1.0, 0, 0, 0, 0))


def test_reference_law_names_the_laws_it_offers():
    """The numpy reference offers the paper's three laws only, and its error says so (not the five
    laws make_law builds)."""
    with pytest.raises(ParameterError) as err:
        make_reference_law("adaptive", ExoModel.from_subject("M01"))
    assert str(err.value) == "controller: expected one of the reference laws ('pd', 'pd_g', 'ct'), got 'adaptive'"


@pytest.mark.parametrize("name", ["pd", "pd_g", "ct", "adaptive", "sliding_mode"])
@pytest.mark.parametrize("pelvis", [False, True])
def test_torque_one_is_torque_bit_for_bit(model, rng, name, pelvis):
    """ControlLaw.torque_one (the controller node's one-state path) against torque: the same
    torques, parts and next states, exactly, over a chain of updates carrying the law's state; with
    a torque limit too."""
    for limit in (np.zeros(6), np.full(6, 30.0)):
        law = make_law(name, model, Gains(KP, KD, limit))
        qa, qda, q_d, qd_d, qdd_d = states(rng, 40)
        pel = rng.normal(size=(40, 2)) if pelvis else [None] * 40
        x_ref = x_one = law.initial_state()
        for i in range(40):
            ref = law.torque(x_ref, 0.001 * i, qa[i], qda[i], q_d[i], qd_d[i], qdd_d[i], pel[i], dt=1e-3)
            one = law.torque_one(x_one, 0.001 * i, qa[i], qda[i], q_d[i], qd_d[i], qdd_d[i], pel[i], dt=1e-3)
            for a, b in zip(ref, one):
                np.testing.assert_array_equal(a, b)
            x_ref, x_one = ref.state, one.state
    # without the desired acceleration (the laws that do not need it)
    law = make_law(name, model)
    if not law.needs_qdd:
        x = law.initial_state()
        ref = law.torque(x, 0.0, qa[0], qda[0], q_d[0], qd_d[0], dt=1e-3)
        one = law.torque_one(x, 0.0, qa[0], qda[0], q_d[0], qd_d[0], dt=1e-3)
        for a, b in zip(ref, one):
            np.testing.assert_array_equal(a, b)


def test_torque_one_errors_are_torques(model, rng):
    """What torque_one does not take on its fast path goes through torque: the same errors (a
    non-finite input named with its index, a torque that overflows, CT without qdd_d, a wrong
    shape), and lists or (1, 6) arrays give torque's answer."""
    law = make_law("ct", model)
    x = law.initial_state()
    qa, qda, q_d, qd_d, qdd_d = (a[0] for a in states(rng, 1))
    bad = qd_d.copy()
    bad[4] = np.nan
    with pytest.raises(NonFiniteError, match=r"qd_d: expected finite values, got nan at index \(4,\)"):
        law.torque_one(x, 0.0, qa, qda, q_d, bad, qdd_d)
    with pytest.raises(NonFiniteError, match="tau: expected finite torques from the ct law"):
        law.torque_one(x, 0.0, np.zeros(6), np.full(6, 1e307), np.zeros(6), np.zeros(6), np.zeros(6))
    with pytest.raises(ParameterError, match="qdd_d: expected the desired acceleration"):
        law.torque_one(x, 0.0, qa, qda, q_d, qd_d)
    with pytest.raises(ShapeError, match=r"qd: expected shape \(6,\), got \(5,\)"):
        law.torque_one(x, 0.0, qa, qda[:5], q_d, qd_d, qdd_d)
    ref = law.torque(x, 0.0, qa, qda, q_d, qd_d, qdd_d)
    np.testing.assert_array_equal(law.torque_one(x, 0.0, qa.tolist(), qda, q_d, qd_d, qdd_d).tau, ref.tau)
    # finite inputs whose sum overflows are still finite inputs
    pd = make_law("pd", model)
    big, z = np.array([1e308, 1e308, 0, 0, 0, 0.0]), np.zeros(6)
    one = pd.torque_one(pd.initial_state(), 0.0, big, z, big, z, z)
    np.testing.assert_array_equal(one.tau, pd.torque(pd.initial_state(), 0.0, big, z, big, z, z).tau)
    np.testing.assert_array_equal(one.tau, 0.0)
