"""The verdict of a run (issue #21, defect b): a run whose controller never acted is no success,
and the late-period count never exceeds the run's periods. Fake clock, no ROS, deterministic
(the stepper and helpers of test_stepping)."""

from exo_sim.stepping import EXIT_ERROR, EXIT_OK, NO_COMMAND_APPLIED, EndReason, Mode

from test_stepping import P, make, run_realtime


def _late_start(end_k, late_s, answer_every=None):
    """Real time: the first tick ``late_s`` after phase 0 (a loaded machine), then one tick per
    period; no controller (or one that answers nothing in time)."""
    st, sink = make(mode=Mode.REALTIME, end_k=end_k)
    epoch = 100.0
    st.start(epoch - 0.5)
    st.on_timer(epoch + 1e-5)            # the state at t = 0 goes out
    i = 0
    while not st.finished:
        st.on_timer(epoch + late_s + i * P + 1e-5)
        i += 1
    return st, sink


def test_the_listed_case_a_late_plant_with_no_command_is_a_failure_with_a_right_count():
    # the issue: started ~1.6 s after phase 0, a 1051-period run caught up at once on the safe torque
    st, sink = _late_start(1051, 1.6)
    fin = sink.last("finished")
    assert st.exit_code == EXIT_ERROR and fin["reason"] == NO_COMMAND_APPLIED
    assert fin["steps"] == 1051 and fin["safe_steps"] == 1051
    assert fin["missed_periods"] <= fin["steps"]
    assert not fin["sustained"]
    for r in fin["not_sustained"]:
        if "caught up late" in r:
            late, of = (int(x) for x in r.split(" periods")[0].split(" of "))
            assert late <= of == 1051, r


def test_late_by_more_than_the_whole_run_counts_each_period_once():
    # ours: 5 s late for a 100-period run (50 x its length): 99 caught up late, not 4999
    st, sink = _late_start(100, 5.0)
    fin = sink.last("finished")
    assert fin["missed_periods"] == 99 and fin["steps"] == 100
    assert any(r.startswith("99 of 100 periods caught up late") for r in fin["not_sustained"]), fin


def test_lockstep_with_no_controller_at_all_is_a_failure():
    # ours: lock-step, the controller never answers: the watchdog steps on the safe torque to the end
    st, sink = make(end_k=50, first_command_timeout_s=0.01, command_timeout_s=0.01)
    now = 0.0
    st.start(now)
    while not st.finished:
        now += 1e-3
        st.on_timer(now)
    fin = sink.last("finished")
    assert st.exit_code == EXIT_ERROR and fin["reason"] == NO_COMMAND_APPLIED and fin["safe_steps"] == 50


def test_a_controller_that_acted_once_keeps_the_run_a_success():
    # ours: the boundary of the rule: one period on a command is a run the controller acted in
    st, sink = run_realtime(0.4, 300, end_k=300, dead=(0.002, 1.0))
    fin = sink.last("finished")
    assert fin["safe_steps"] < fin["steps"] and st.exit_code == EXIT_OK and fin["reason"] == EndReason.DONE.value
    assert not fin["sustained"]  # yet it says the safe torque carried most of it


def test_a_normal_realtime_run_is_unchanged():
    st, sink = run_realtime(0.4, 300, end_k=300)
    fin = sink.last("finished")
    assert st.exit_code == EXIT_OK and fin["sustained"] and fin["missed_periods"] == 0


def test_shortfalls_are_typed_one_per_reason_with_the_shares():
    """The verdict's reasons come typed too (exo-analyze reads the codes, never the sentences),
    one code per reason, with the shares of the periods late and on the safe torque."""
    from exo_sim.stepping import Shortfall

    st, sink = _late_start(end_k=200, late_s=0.05)
    fin = sink.last("finished")
    assert len(fin["shortfalls"]) == len(fin["not_sustained"]) and not fin["sustained"]
    assert Shortfall.SAFE_TORQUE.value in fin["shortfalls"] and Shortfall.LATE_PERIODS.value in fin["shortfalls"]
    assert all(Shortfall(c) for c in fin["shortfalls"])
    assert fin["safe_torque_share"] == st.stats.safe_steps / st.stats.steps
    assert fin["late_share"] == min(st.stats.late_periods, st.stats.steps) / st.stats.steps
    assert 0 < fin["late_share"] <= 1 and fin["safe_torque_share"] == 1.0
