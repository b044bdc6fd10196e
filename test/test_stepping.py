"""The plant's stepping protocol (exo_sim.stepping.Stepper) driven by a fake clock: lock-step
handshake, stale / duplicate / missing commands, the watchdog and the safe torque, the recorder's
flow control, real-time pacing with late commands and stalls of the plant or the controller.
No ROS, no sleeps: every test is deterministic."""

import math

import numpy as np
import pytest

from exo_control.laws import make_law
from exo_dynamics import ExoModel
from exo_dynamics.errors import ParameterError
from exo_gait_player.default import default_reference
from exo_sim.plant import SteppedPlant
from exo_sim.simulate import SimSettings, simulate
from exo_sim.stepping import (EXIT_DIVERGED, EXIT_OK, FIRST_STATE_LEAD_S, EndReason, Mode, SafeTorque, Stepper,
                              SteppingSettings, next_tick, periods_ended)

MODEL = ExoModel.from_subject("M01")
REF = default_reference(1.2)
P = 1e-3  # control period, s (1 kHz)
OFFSETS = np.array([3.0, -2.0, 1.0, -1.5, 2.5, -3.0])


class Sink:
    """Records what the stepper publishes."""

    def __init__(self):
        self.states, self.clocks, self.events = [], [], []

    def state(self, stamp_ns, names, position, velocity, effort, safe):
        self.states.append((stamp_ns, np.array(position[1:7]), np.array(velocity[1:7]),
                            np.array(effort[1:7]), safe))

    def clock(self, stamp_ns):
        self.clocks.append(stamp_ns)

    def event(self, kind, t_s, **data):
        self.events.append((kind, t_s, data))

    def kinds(self):
        return [e[0] for e in self.events]

    def last(self, kind):
        return [e[2] for e in self.events if e[0] == kind][-1]


def make(mode=Mode.LOCKSTEP, end_k=200, flow_control=False, engine="numpy", **settings):
    plant = SteppedPlant(MODEL, REF, 1000.0, 1e-3, OFFSETS, engine=engine)
    sink = Sink()
    st = Stepper(plant, SteppingSettings(mode=mode, **settings), sink, end_k, epoch_ns=5_000_000_000,
                 epoch_s=100.0, flow_control=flow_control)
    return st, sink


LAW = make_law("pd", MODEL)


def answer(state, law=LAW):
    """The controller: the law's torque for a published state (exact reference at its time)."""
    stamp, q, qd, _, _ = state
    t = (stamp - 5_000_000_000) * 1e-9
    q_d, qd_d, qdd_d = REF.evaluate(t)
    return stamp, law(q, qd, q_d, qd_d, qdd_d)


# ---------------------------------------------------------------------------- lock-step
@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_lockstep_applies_each_answer_to_its_state_and_matches_the_offline_loop(engine):
    st, sink = make(end_k=300, engine=engine)
    assert st.plant.engine == engine
    now = 0.0
    st.start(now)
    while not st.finished:
        now += 1e-4
        st.on_command(*answer(sink.states[-1]), now)
    assert st.exit_code == EXIT_OK and sink.kinds() == ["finished"]
    assert len(sink.states) == 301 and not any(s[4] for s in sink.states)
    np.testing.assert_array_equal(np.diff([s[0] for s in sink.states]), 1_000_000)
    assert sink.clocks == [5_000_000_000 + k * 10_000_000 for k in range(31)]  # 100 Hz and the last
    fin = sink.last("finished")
    assert fin["steps"] == 300 and fin["safe_steps"] == 0 and fin["reason"] == EndReason.DONE.value
    # the same closed loop offline (sampled mode, same offsets): identical states
    q0, qd0, _ = REF.evaluate(0.0)
    from exo_dynamics.joints import clinical_rate_to_model

    off = simulate(MODEL.leg_dynamics(), LAW, REF.evaluate, (q0 + clinical_rate_to_model(OFFSETS))[None],
                   qd0[None], 0.3 + 1e-9, SimSettings("sampled", 1000.0, output_dt=0.001))
    for k in (0, 1, 57, 299):
        np.testing.assert_allclose(sink.states[k][1], off.q[0, k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(sink.states[k + 1][3], off.tau[0, k], rtol=0, atol=1e-9)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("rate_hz", [1000.0, 500.0])
def test_actuator_lag_and_armature_match_the_offline_loop(rate_hz, engine):
    """The plant's actuator (a 12 Hz torque bandwidth and the geared_24 armature) integrates as
    the offline runner's: the same states to 1e-12 at 1 kHz and at 500 Hz (two RK4 sub-steps per
    period); at 1 kHz (one sub-step) the state's effort is the offline applied torque too."""
    from exo_dynamics.joints import clinical_rate_to_model
    from exo_sim.disturbances import Disturbances, drive_armature

    actuator = Disturbances(torque_bandwidth_hz=12.0, armature_kg_m2=drive_armature("geared_24"))
    law = make_law("ct", MODEL)
    plant = SteppedPlant(MODEL, REF, rate_hz, 1e-3, OFFSETS, actuator=actuator, engine=engine)
    assert plant.engine == engine
    period_ns = int(round(1e9 / rate_hz))
    end_k = int(0.3 * rate_hz)
    sink = Sink()
    st = Stepper(plant, SteppingSettings(mode=Mode.LOCKSTEP), sink, end_k, epoch_ns=0, epoch_s=0.0,
                 flow_control=False)
    now = 0.0
    st.start(now)
    while not st.finished:
        stamp, q, qd, _, _ = sink.states[-1]
        now += 1e-4
        st.on_command(stamp, law(q, qd, *REF.evaluate(stamp * 1e-9)), now)
    assert st.exit_code == EXIT_OK and len(sink.states) == end_k + 1
    q0, qd0, _ = REF.evaluate(0.0)
    off = simulate(MODEL.leg_dynamics(), law, REF.evaluate, (q0 + clinical_rate_to_model(OFFSETS))[None],
                   qd0[None], end_k / rate_hz + 1e-9, SimSettings("sampled", rate_hz, output_dt=period_ns * 1e-9),
                   disturbances=actuator)
    plain = simulate(MODEL.leg_dynamics(), law, REF.evaluate, (q0 + clinical_rate_to_model(OFFSETS))[None],
                     qd0[None], end_k / rate_hz + 1e-9, SimSettings("sampled", rate_hz, output_dt=period_ns * 1e-9))
    assert np.abs(off.q[0, end_k] - plain.q[0, end_k]).max() > 1e-4   # the actuator does act
    for k in (0, 1, 57, end_k - 1, end_k):
        np.testing.assert_allclose(sink.states[k][1], off.q[0, k], rtol=0, atol=1e-12)
        if rate_hz == 1000.0 and k < end_k:
            np.testing.assert_allclose(sink.states[k + 1][3], off.tau[0, k], rtol=0, atol=1e-9)


def test_plant_actuator_refuses_the_controllers_disturbances():
    from exo_sim.disturbances import Disturbances

    with pytest.raises(ParameterError, match="actuator: expected only a torque bandwidth"):
        SteppedPlant(MODEL, REF, 1000.0, 1e-3, OFFSETS, actuator=Disturbances(delay_periods=1))


def test_stale_duplicate_and_unstamped_commands():
    st, sink = make(end_k=10)
    st.start(0.0)
    stamp, tau = answer(sink.states[-1])
    st.on_command(stamp - 1_000_000, tau, 0.001)        # an older state's answer
    st.on_command(stamp + 1, tau, 0.001)                # a stamp between states
    assert len(sink.states) == 1
    st.on_command(stamp, tau, 0.002)                    # the answer
    st.on_command(stamp, tau, 0.002)                    # again: that state is gone
    assert len(sink.states) == 2
    st.on_command(None, answer(sink.states[-1])[1], 0.003)  # no stamp: answers the current state
    assert len(sink.states) == 3
    st.abort(0.004, EndReason.STOPPED)
    fin = sink.last("finished")
    # the repeated answer is an answer to a state that has gone by: stale, like the first two
    assert (fin["stale_commands"], fin["duplicate_commands"], fin["reason"]) == (3, 0, EndReason.STOPPED.value)


def test_watchdog_safe_torque_recomputed_each_period_then_resume():
    st, sink = make(end_k=2000, command_timeout_s=0.2, safe_damping=20.0)
    now = 0.0
    st.start(now)
    for _ in range(50):                                   # 50 answered steps
        now += 1e-4
        st.on_command(*answer(sink.states[-1]), now)
    for i in range(1, 100):                               # the controller goes silent
        now += 0.01
        st.on_timer(now)
    assert "command_timeout" in sink.kinds()
    safe = [s for s in sink.states if s[4]]
    # one safe step per period of wall time after the timeout (0.99 s - 0.2 s timeout - 1e-4)
    assert abs(len(safe) - round((now - 0.2 - 50e-4) / P)) <= 2
    for prev, cur in zip(sink.states[50:-1], sink.states[51:]):   # -d qd at the start of each period
        np.testing.assert_allclose(cur[3], -20.0 * prev[2], rtol=0, atol=1e-12)
    # the controller comes back answering an older state: hand-shake again, then its answers
    old = sink.states[-3]
    st.on_command(*answer(old), now)
    assert sink.kinds()[-1] == "commands_resumed"
    n = len(sink.states)
    st.on_timer(now + 0.05)                               # no safe steps while handshaking
    assert len(sink.states) == n
    st.on_command(*answer(sink.states[-1]), now + 0.05)
    assert len(sink.states) == n + 1 and not sink.states[-1][4]


def test_first_answer_gets_its_own_timeout():
    """Lock-step: the first state waits first_command_timeout_s (a loaded machine's slow start),
    every later one command_timeout_s."""
    st, sink = make(end_k=100, command_timeout_s=0.1, first_command_timeout_s=2.0)
    st.start(0.0)
    st.on_timer(1.5)                                       # past command_timeout_s: still waiting
    assert sink.kinds() == [] and len(sink.states) == 1
    st.on_command(*answer(sink.states[-1]), 1.6)           # the first answer, late
    assert len(sink.states) == 2
    st.on_timer(1.75)                                      # now the short timeout applies
    assert sink.kinds()[0] == "command_timeout"
    st2, sink2 = make(end_k=100, command_timeout_s=0.1, first_command_timeout_s=2.0)
    st2.start(0.0)
    st2.on_timer(2.1)                                      # no first answer at all
    assert sink2.kinds()[0] == "command_timeout" and sink2.events[0][2]["timeout_s"] == 2.0


def _run_lockstep(pauses, alive=True, end_k=120, **settings):
    """A lock-step run answered at once, except that the answer to state k comes after
    pauses[k] s of wall time (the stepper's watchdog ticking every 20 ms meanwhile)."""
    st, sink = make(end_k=end_k, **settings)
    now = 0.0
    st.start(now)
    st.on_controller(alive, now)
    while not st.finished:
        k = len(sink.states) - 1
        wait_until = now + pauses.get(k, 1e-4)
        while now + 0.02 < wait_until and not st.finished:
            now += 0.02
            st.on_timer(now)
        if st.finished:
            break
        now = wait_until
        st.on_command(*answer(sink.states[-1]), now)
    return st, sink


def test_lockstep_waits_for_a_live_controller_and_the_run_is_unchanged():
    """A live controller answering late (a loaded machine, a controller stopped for 2 s, 60 s)
    gives the same states, bit for bit, as one answering at once; no safe torque, no timeout."""
    _, ref = _run_lockstep({})
    for pauses in ({30: 2.0}, {5: 0.6, 6: 0.9, 70: 2.0}, {0: 40.0, 50: 60.0}):
        st, sink = _run_lockstep(pauses, command_timeout_s=0.5, first_command_timeout_s=30.0,
                                 live_command_timeout_s=120.0)
        assert sink.kinds() == ["finished"], pauses
        assert not any(s[4] for s in sink.states)
        assert len(sink.states) == len(ref.states)
        for a, b in zip(ref.states, sink.states):
            assert a[0] == b[0]
            for x, y in zip(a[1:4], b[1:4]):
                np.testing.assert_array_equal(x, y)
        assert sink.last("finished")["command_timeouts"] == 0


def test_lockstep_without_liveliness_keeps_the_short_timeout():
    """The same late answer from a controller not known to be alive: the safe torque."""
    st, sink = _run_lockstep({30: 2.0}, alive=False, command_timeout_s=0.5)
    assert "command_timeout" in sink.kinds()
    ev = [e[2] for e in sink.events if e[0] == "command_timeout"][0]
    assert ev["controller_alive"] is False and ev["timeout_s"] == 0.5 and ev["step"] == 30
    assert sink.last("finished")["safe_steps"] > 0 and sink.last("finished")["command_timeouts"] == 1


def test_lockstep_live_controller_gets_the_long_bound():
    st, sink = make(end_k=100, command_timeout_s=0.1, live_command_timeout_s=5.0)
    st.start(0.0)
    st.on_controller(True, 0.0)
    st.on_command(*answer(sink.states[-1]), 0.001)
    st.on_timer(4.9)
    assert sink.kinds() == [] and len(sink.states) == 2 and st.answer_timeout_s() == 5.0
    st.on_timer(5.1)
    ev = sink.events[0]
    assert ev[0] == "command_timeout" and ev[2]["controller_alive"] is True and ev[2]["timeout_s"] == 5.0
    assert st.needs_pacer


def test_lockstep_controller_found_gone_gets_the_safe_torque_at_once():
    """Alive while its answer is awaited for 3 s, then gone (its liveliness lease expired: the
    process was killed): the wait is already past command_timeout_s, so the safe torque starts
    the moment the loss is observed, and the event says the controller was gone."""
    st, sink = make(end_k=5000, command_timeout_s=0.5)
    st.start(0.0)
    st.on_controller(True, 0.0)
    st.on_command(*answer(sink.states[-1]), 0.001)
    for i in range(1, 150):
        st.on_timer(0.001 + 0.02 * i)                       # 3 s: waiting, alive
    assert sink.kinds() == [] and not st.needs_pacer
    st.on_controller(False, 3.0)
    ev = sink.events[0]
    assert ev[0] == "command_timeout" and ev[2]["controller_alive"] is False and ev[2]["waited_s"] > 2.9
    assert st.needs_pacer and sink.states[-1][4]            # the first safe step, now
    n = len(sink.states)
    st.on_timer(3.1)                                          # then one per period of wall time
    assert abs(len(sink.states) - n - 100) <= 1 and all(s[4] for s in sink.states[n:])
    st.on_controller(True, 3.1)                               # back (SIGCONT): hand-shake again
    st.on_command(*answer(sink.states[-2]), 3.1)
    assert sink.kinds()[-1] == "commands_resumed" and not st.needs_pacer


def test_zero_safe_torque():
    st, sink = make(end_k=100, command_timeout_s=0.1, first_command_timeout_s=0.1, safe_torque=SafeTorque.ZERO)
    st.start(0.0)
    st.on_timer(0.2)
    st.on_timer(0.25)
    assert all((s[3] == 0).all() for s in sink.states[1:]) and len(sink.states) > 40


def test_flow_control_never_runs_ahead_of_the_recorder():
    window = 20
    st, sink = make(end_k=100, flow_control=True, record_window=window, record_timeout_s=5.0)
    now = 0.0
    st.start(now)
    acked = -1
    waits = 0
    for _ in range(400):
        now += 1e-3
        n = len(sink.states)
        st.on_command(*answer(sink.states[-1]), now)
        k = (sink.states[-1][0] - 5_000_000_000) // 1_000_000
        assert k - acked <= window                       # never beyond the window
        if len(sink.states) == n:                         # the plant waits for the recorder ...
            waits += 1
            acked = k - 5                                 # ... which catches up, but not fully
            st.on_progress(5_000_000_000 + acked * 1_000_000, now)
        if len(sink.states) == 101:                      # the last state is out
            break
    assert not st.finished                                # held until the recorder has it
    st.on_progress(5_000_000_000 + 100 * 1_000_000, now + 0.01)
    assert st.finished and len(sink.states) == 101
    fin = sink.last("finished")
    assert fin["flow_control"] and fin["recorder_waits"] == waits >= 4


def test_silent_recorder_is_given_up_after_its_timeout():
    st, sink = make(end_k=100, flow_control=True, record_window=10, record_timeout_s=2.0)
    now = 0.0
    st.start(now)
    for _ in range(30):
        now += 1e-3
        st.on_command(*answer(sink.states[-1]), now)
    assert len(sink.states) == 10                        # states 0..9: the window
    st.on_timer(now + 1.0)
    assert "recorder_stalled" not in sink.kinds()
    st.on_timer(now + 2.5)
    assert sink.kinds() == ["recorder_stalled"] and len(sink.states) == 11  # the held answer applied
    while not st.finished:
        now += 1e-3
        st.on_command(*answer(sink.states[-1]), now + 3)
    assert len(sink.states) == 101 and st.exit_code == EXIT_OK


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_divergence_ends_the_run(engine):
    st, sink = make(end_k=500, engine=engine)
    st.start(0.0)
    for i in range(500):
        st.on_command(sink.states[-1][0], np.full(6, 5e4), 0.001 * i)
        if st.finished:
            break
    assert st.exit_code == EXIT_DIVERGED and sink.kinds()[-2:] == ["diverged", "finished"]


@pytest.mark.parametrize("rate, max_dt", [(1000.0, 1e-3), (400.0, 1e-3), (100.0, 1e-3)])
def test_compiled_period_equals_the_numpy_reference(rate, max_dt):
    """The plant's compiled period (exo_sim._kernel.held_rk4_step) against the numpy path: the
    same states under random torques, through the sub-steps, to the divergence at the same time."""
    a = SteppedPlant(MODEL, REF, rate, max_dt, OFFSETS)
    b = SteppedPlant(MODEL, REF, rate, max_dt, OFFSETS, engine="compiled")
    assert (a.engine, b.engine) == ("numpy", "compiled")
    rng = np.random.default_rng(3)
    for k in range(300):
        tau = rng.normal(0.0, 30.0, 6) * (1 + k // 100) ** 4  # grows until the legs diverge
        assert a.advance(tau) == b.advance(tau)
        np.testing.assert_allclose(b.qa, a.qa, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.qda, a.qda, rtol=0, atol=1e-12)
        if a.diverged:
            break
    assert a.diverged and b.diverged and a.diverged_at_s == b.diverged_at_s and a.k == b.k


def test_compiled_plant_with_a_prescribed_pelvis_runs_the_numpy_path():
    plant = SteppedPlant(MODEL, REF, 1000.0, 1e-3, OFFSETS, "prescribed", engine="compiled")
    assert plant.engine == "numpy"
    with pytest.raises(ParameterError, match="engine"):
        SteppedPlant(MODEL, REF, 1000.0, 1e-3, OFFSETS, engine="fortran")


# ---------------------------------------------------------------------------- real time
def run_realtime(latency_periods, ticks, *, law=LAW, stall=None, dead=None, end_k=10_000, setup=None,
                 watchdog=None, **settings):
    """Ticks every period (optionally a plant stall: no tick in [a, b) s); the controller answers
    each state ``latency_periods`` later (none while ``dead`` = (a, b) s); ``setup(stepper)``
    before the start; ``watchdog`` = (every n periods, phase in periods): the node's slow
    watchdog calls, between the ticks (before the answers that arrive later in the period)."""
    st, sink = make(mode=Mode.REALTIME, end_k=end_k, **settings)
    if setup is not None:
        setup(st)
    pending = []  # (arrival time, stamp, tau)
    epoch = 100.0
    st.start(epoch - 0.5)
    seen = 0
    for i in range(ticks + 1):
        now = epoch + i * P + 1e-5
        if stall and stall[0] <= now - epoch < stall[1]:
            continue
        for arrival, stamp, tau in [p for p in pending if p[0] <= now]:
            st.on_command(stamp, tau, arrival)
        pending = [p for p in pending if p[0] > now]
        st.on_timer(now)
        if watchdog and i % watchdog[0] == 0:
            published = len(sink.states)
            st.on_watchdog(epoch + (i + watchdog[1]) * P)
            assert len(sink.states) == published, "the watchdog published a state"
        for s in sink.states[seen:]:
            t_pub = now
            if not (dead and dead[0] <= now - epoch < dead[1]):
                pending.append((t_pub + latency_periods * P, *answer(s, law)))
        seen = len(sink.states)
        if st.finished:
            break
    return st, sink


def test_realtime_answers_within_the_period_are_applied_without_delay():
    st, sink = run_realtime(0.4, 300)
    assert len(sink.states) == 301 and not any(s[4] for s in sink.states)
    for prev, cur in zip(sink.states[:-1], sink.states[1:]):
        np.testing.assert_allclose(cur[3], answer(prev)[1], atol=1e-12)   # age 0
    st.abort(100.4)
    fin = sink.last("finished")
    assert fin["missed_periods"] == 0 and fin["safe_steps"] == 0 and fin["stalls"] == 0
    assert fin["latency_ms_p50"] == pytest.approx(0.4, abs=1e-6)


def test_the_pacers_rules_round_to_the_nearest_boundary_and_never_burst():
    """periods_ended / next_tick: the rules the plant's pacer and bench/platform_floor.py share."""
    assert [periods_ended(100.0 + x * P, 100.0, P) for x in (-2.6, -0.6, -0.4, 0.0, 0.49, 0.51, 3.2)] == \
        [-3, -1, 0, 0, 0, 1, 3]
    assert next_tick(1.0, 1.0, P) == pytest.approx(1.001)          # on time: the next boundary
    assert next_tick(1.0, 1.0004, P) == pytest.approx(1.001)       # a little late: the same
    assert next_tick(1.0, 1.0027, P) == pytest.approx(1.003)       # 2.7 periods late: the next one due
    assert next_tick(1.0, 1.0031, P) == pytest.approx(1.004)       # (not the ones missed: no burst)


def test_realtime_the_first_state_goes_out_early_so_a_slow_first_answer_is_in_time():
    """The state at t = 0 goes out FIRST_STATE_LEAD_S early (whole periods) and no earlier: a first
    answer that takes 1.3 periods (a cold controller: measured 0.7-1.3 ms) is in hand when period 0
    ends, and every period runs on the answer to its own state, none late, none on the safe torque."""
    lead = math.ceil(FIRST_STATE_LEAD_S / P - 1e-9)
    assert lead == 2  # 1 kHz
    st, sink = make(mode=Mode.REALTIME, end_k=50)
    epoch = 100.0
    st.start(epoch - 0.5)
    pending, sent = [], []
    for i in range(-lead - 3, 51):
        now = epoch + i * P + 1e-5
        for arrival, stamp, tau in [p for p in pending if p[0] <= now]:
            st.on_command(stamp, tau, arrival)
        pending = [p for p in pending if p[0] > now]
        st.on_timer(now)
        for s in sink.states[len(sent):]:
            sent.append(i)
            pending.append((now + (1.3 if len(sent) == 1 else 0.4) * P, *answer(s)))
        if st.finished:
            break
    assert sent[:3] == [-lead, 1, 2]          # the first state early, then one per period on time
    assert sink.states[0][0] == 5_000_000_000  # ... stamped t = 0 all the same
    for prev, cur in zip(sink.states[:-1], sink.states[1:]):
        np.testing.assert_allclose(cur[3], answer(prev)[1], atol=1e-12)   # age 0, the first one too
    fin = sink.last("finished")
    assert fin["missed_periods"] == 0 and fin["safe_steps"] == 0 and fin["steps"] == 50


def test_realtime_command_age_lowered_by_the_node_refuses_one_period_old_answers():
    """The plant node lowers the age to the running law's safe one (PD at 1 kHz: 0): every answer
    arriving one period late then gives the safe torque, none is applied as a delay."""
    st, sink = run_realtime(1.4, 100, setup=lambda s: s.set_max_command_age(0))
    assert all(s[4] for s in sink.states[1:])
    st.abort(100.1)
    fin = sink.last("finished")
    assert fin["max_command_age"] == 0 and fin["safe_steps"] == fin["steps"] > 0
    st, sink = run_realtime(1.4, 100)                     # the same answers at age 1: applied
    assert not any(s[4] for s in sink.states[2:])
    for bad in (-1, 1.5, True):
        with pytest.raises(ParameterError, match="max_command_age: expected an integer >= 0"):
            st.set_max_command_age(bad)


def test_realtime_one_period_late_is_a_delay_two_is_never_held():
    st, sink = run_realtime(1.4, 200)
    assert not any(s[4] for s in sink.states[2:])
    for prev2, cur in zip(sink.states[:-2], sink.states[2:]):
        np.testing.assert_allclose(cur[3], answer(prev2)[1], atol=1e-12)  # age 1
    st, sink = run_realtime(2.4, 200)                     # PD with 2 periods of delay diverges ...
    assert all(s[4] for s in sink.states[1:])             # ... so it is never applied
    for prev, cur in zip(sink.states[:-1], sink.states[1:]):
        np.testing.assert_allclose(cur[3], -20.0 * prev[2], atol=1e-12)  # safe torque, each period
    assert np.isfinite([s[1] for s in sink.states]).all() and "diverged" not in sink.kinds()
    st, sink = run_realtime(2.4, 200, max_command_age=2)   # allowed: the delay is applied ...
    assert "diverged" in sink.kinds()                       # ... and PD diverges (why the default is 1)


def test_realtime_pacer_on_the_period_boundaries_counts_no_jitter_as_late():
    """pacer_delay: the time to the next boundary of the run's periods (where the node starts its
    timer). Ticks on the boundaries with up to 40 % of a period of jitter either way make no late
    period; the same jitter (a few us) around half a period, the phase of a timer started anywhere,
    made about one late period in four ticks."""
    st, _ = make(mode=Mode.REALTIME, end_k=300)
    assert st.pacer_delay(100.0003) == pytest.approx(0.0007, abs=1e-9)
    assert st.pacer_delay(99.9996) == pytest.approx(0.0004, abs=1e-9)
    assert make()[0].pacer_delay(100.0003) == 0.0  # lock-step: no phase to keep

    def late_periods(phase, jitter):
        st, sink = make(mode=Mode.REALTIME, end_k=300)
        st.start(99.5)
        rng = np.random.default_rng(3)
        for i in range(301):
            st.on_timer(100.0 + (i + phase + rng.uniform(-jitter, jitter)) * P)
        st.abort(101.0)
        return sink.last("finished")["missed_periods"]

    assert late_periods(0.0, 0.4) == 0
    assert late_periods(0.5, 0.004) > 50  # measured: 79 of 300


def test_realtime_watchdog_between_ticks_integrates_nothing():
    """The node's watchdog calls the stepper at its own phase (every 20 ms). In real time it must
    not tick: a tick at 0.6 of a period rounds to the next boundary, so it integrated that period
    before its answer (due at 0.7) on the previous period's command (or the safe torque where
    that one was too old), published the next state 0.4 periods early and counted a period
    error of 0.4 periods. Measured before the fix, here: 15 of 300 periods on a one-period-old
    command, period error max 590 us."""
    st, sink = run_realtime(0.7, 300, end_k=300, watchdog=(20, 0.6))
    assert [s[0] for s in sink.states] == [5_000_000_000 + k * 1_000_000 for k in range(301)]
    assert not any(s[4] for s in sink.states)
    for prev, cur in zip(sink.states[:-1], sink.states[1:]):
        np.testing.assert_allclose(cur[3], answer(prev)[1], atol=1e-12)   # age 0: its own answer
    fin = sink.last("finished")
    assert fin["safe_steps"] == 0 and fin["missed_periods"] == 0
    assert fin["period_error_us_max"] < 1.0, fin["period_error_us_max"]  # only the pacer's ticks count
    lock, _ = make(end_k=300)                                  # lock-step: the watchdog is its timer
    lock.start(0.0)
    lock.on_watchdog(100.0)                                    # far past every timeout, no answer
    assert lock._degraded and lock.stats.command_timeouts == 1


def test_realtime_plant_stall_is_caught_up_period_by_period_on_the_safe_torque():
    st, sink = run_realtime(0.4, 400, stall=(0.1005, 0.1505))
    stamps = np.array([s[0] for s in sink.states])
    np.testing.assert_array_equal(np.diff(stamps), 1_000_000)  # every period's state, in order
    safe = np.array([s[4] for s in sink.states])
    assert 45 <= safe.sum() <= 52                              # the stalled periods, no held torque
    stall = sink.last("stall")
    assert stall["cause"] == "plant" and 45 <= stall["periods"] <= 52
    st.abort(100.5)
    fin = sink.last("finished")
    assert fin["missed_periods"] >= 45
    # where: the one tick after the stall, at about 0.10 s of the run, caught up all it missed
    assert len(fin["late_ticks"]) == 1 and fin["late_ticks"][0][1] == fin["missed_periods"], fin["late_ticks"]
    assert 0.099 <= fin["late_ticks"][0][0] <= 0.102, fin["late_ticks"]


def test_realtime_dead_controller_is_announced_and_resumes():
    st, sink = run_realtime(0.4, 1500, dead=(0.2, 0.9), command_timeout_s=0.3)
    kinds = sink.kinds()
    assert kinds.index("command_timeout") < kinds.index("stall") < kinds.index("commands_resumed")
    stall = sink.last("stall")
    assert stall["cause"] == "controller" and 690 <= stall["periods"] <= 710
    assert not any(s[4] for s in sink.states[-100:])   # back on commands


def test_realtime_stale_duplicate_future_commands():
    st, sink = make(mode=Mode.REALTIME, end_k=100)
    st.start(99.0)
    st.on_timer(100.0)
    st.on_timer(100.001)
    stamp, tau = answer(sink.states[-1])
    st.on_command(stamp, tau, 100.0012)
    st.on_command(stamp, tau, 100.0013)                       # duplicate
    st.on_command(stamp - 1_000_000, tau, 100.0014)           # older than the one in hand
    st.on_command(stamp + 5_000_000, tau, 100.0015)           # a state not published yet
    st.abort(100.002)
    fin = sink.last("finished")
    assert (fin["duplicate_commands"], fin["stale_commands"]) == (1, 2)


def test_settings_are_validated():
    with pytest.raises(ParameterError, match="command_timeout_s: expected a finite number of seconds > 0, got 0"):
        SteppingSettings(command_timeout_s=0)
    with pytest.raises(ParameterError, match="max_command_age: expected an integer >= 0, got -1"):
        SteppingSettings(max_command_age=-1)


def test_realtime_result_says_whether_the_rate_was_sustained():
    """The finished event says sustained, or why not (never a silent degradation)."""
    st, sink = run_realtime(0.4, 300, end_k=300)
    fin = sink.last("finished")
    assert fin["sustained"] and fin["not_sustained"] == [] and fin["requested_rate_hz"] == pytest.approx(1000.0)
    # a plant stall of 40 ms in a 300-period run: caught up late, and on the safe torque
    st, sink = run_realtime(0.4, 300, end_k=300, stall=(0.1, 0.14))
    fin = sink.last("finished")
    assert not fin["sustained"]
    assert any("periods caught up late" in r for r in fin["not_sustained"])
    # a dead controller for 30 % of the run: periods on the safe torque
    st, sink = run_realtime(0.4, 300, end_k=300, dead=(0.1, 0.2))
    fin = sink.last("finished")
    assert not fin["sustained"] and any("on the safe torque" in r for r in fin["not_sustained"])


# ---------------------------------------------------------------------------- start-up (exo_sim.startup)
def test_startup_from_the_stream_waits_for_sample_length_and_topics():
    import math

    from exo_sim.startup import DesiredSource, Startup

    s = Startup(DesiredSource.STREAM, 0.0, 60.0, now=0.0)
    assert s.poll(1.0, [], 1) is None                       # no sample, no length
    s.on_sample(7_000, np.ones(6), np.zeros(6))
    assert s.poll(2.0, [], 1) is None                       # the player's length not known yet
    s.on_stream_length(1.1)
    assert s.poll(3.0, ["/joint_states=2"], 1) is None      # a subscriber missing
    plan = s.poll(4.0, [], 1)
    assert plan.source is DesiredSource.STREAM and plan.epoch_ns == 7_000 and plan.length_s == 1.1
    np.testing.assert_array_equal(plan.initial[0], np.ones(6))
    assert s.poll(5.0, [], 0) is plan                       # decided once
    d = Startup(DesiredSource.STREAM, 2.5, 60.0, now=0.0)   # duration_s given: no event needed
    d.on_sample(0, np.zeros(6), np.zeros(6))
    assert d.poll(0.1, [], 1).length_s == 2.5 and not math.isinf(d.plan.length_s)


def test_startup_auto_without_a_stream_runs_on_its_reference_until_stopped():
    import math

    from exo_sim.startup import DesiredSource, Startup

    s = Startup(DesiredSource.AUTO, 0.0, 60.0, now=0.0)
    assert s.poll(0.5, ["/joint_states=1"], 0) is None      # nobody listens yet: undecided
    plan = s.poll(0.6, [], 0)                               # listened to, no desired publisher
    assert plan.source is DesiredSource.REFERENCE and plan.initial is None and math.isinf(plan.length_s)
    t = Startup(DesiredSource.AUTO, 0.0, 60.0, now=0.0)     # a player in the graph: its stream
    assert t.poll(0.5, [], 1) is None
    t.on_sample(10, np.zeros(6), np.zeros(6))
    t.on_stream_length(1.0)
    assert t.poll(0.6, [], 1).source is DesiredSource.STREAM


def test_startup_times_out_and_says_what_was_missing():
    from exo_sim.startup import DesiredSource, Startup

    s = Startup(DesiredSource.STREAM, 0.0, 5.0, now=10.0)
    assert s.poll(14.9, ["/clock=2"], 1) is None and s.failure is None
    assert s.poll(15.1, ["/clock=2"], 1) is None
    assert "timed out after 5 s" in s.failure and "first desired sample missing" in s.failure
    assert "'/clock=2'" in s.failure
    s.on_sample(0, np.zeros(6), np.zeros(6))
    assert s.poll(16.0, [], 1) is None                      # given up for good


def test_calibration_on_a_fake_clock():
    from exo_sim.startup import calibrate

    t = [0.0]
    calls = []

    def clock():
        return t[0]

    def one_period():
        calls.append(1)
        t[0] += 300e-6                                      # 300 us a period

    c = calibrate(one_period, 1e-3, 0.5, clock=clock)
    assert abs(c.period_cost_us - 300.0) < 1e-6 and c.period_us == 1000.0 and c.sustainable
    assert len(calls) == 334                                 # until 0.1 s of fake time
    slow = calibrate(lambda: t.__setitem__(0, t[0] + 600e-6), 1e-3, 0.5, clock=clock)
    assert not slow.sustainable and slow.to_dict()["period_cost_us"] > 599
