"""How the plant advances: lock-step handshake or real-time pacing, as a plain class.

:class:`Stepper` holds the plant's whole stepping protocol, with no ROS in it: which command is
applied to which control period, the watchdog and the safe torque, the recorder's flow control,
real-time pacing and catch-up, and the timing statistics. The plant node only converts messages
and forwards what happened (a command arrived, the recorder acknowledged, a timer fired) with the
time it happened; the stepper answers through a :class:`Sink` (publish a state, the clock, an
event). Time comes from the caller (``now``, monotonic seconds), so the unit tests drive it with
a fake clock through stalls, late, stale, duplicate and missing commands, deterministically.

Lock-step (``Mode.LOCKSTEP``, simulated time)
    The state of period k is published; the stepper waits for the command answering it (a
    command carries the stamp of the state it answers; answers to other states are stale and
    never applied) and then advances one period with it. How long it waits depends on whether
    the controller is alive (:meth:`Stepper.on_controller`, which the node feeds from what it
    observes: the controller's DDS liveliness, else its commands publisher in the graph, and the
    controller's own ``desired_stream_lost`` event):

    - alive: the answer is waited for up to ``live_command_timeout_s`` (a long bound, for a
      controller that lives but never answers). A loaded or paused machine makes the run
      slower, never different;
    - gone (or not known to be alive): ``command_timeout_s`` after the state went out
      (``first_command_timeout_s`` for the run's first state), counted from the state's
      publication, so a controller found dead after a longer wait gets the safe torque at once.

    Then the plant goes on with the safe torque, one period per period of wall time, recomputed
    from the state at the start of each period (``command_timeout`` event, saying whether the
    controller was alive; states marked), until an answer to the current state arrives
    (``commands_resumed``).
    Flow control: with ``record_window`` > 0 and a recorder acknowledging what it has written
    (the newest recorded state), the plant never runs more than ``record_window`` periods
    ahead of it, so a slow or paused recorder slows the run instead of losing messages. A
    recorder silent for ``record_timeout_s`` while the plant waits is taken as gone
    (``recorder_stalled`` event): the run goes on without flow control. The last state is held
    until the recorder has it (same timeout).

Real time (``Mode.REALTIME``, wall clock)
    Period k covers [epoch + k P, epoch + (k + 1) P). On every timer call the plant integrates,
    period by period, every period that has ended (catching up after a stall of its own) and
    publishes each period's state. The state at t = 0 (the initial state, which the plant holds
    until then) goes out ``FIRST_STATE_LEAD_S`` early, in whole periods: the controller's first
    answer costs two to three times a later one (a cold cache after seconds of waiting, first
    calls: docs/realtime.md), and on time it had made the second period late. Period k is integrated with the latest command received,
    if the state it answers is at most ``max_command_age`` periods old (0: the answer to state k
    itself; 1: one period of delay); an older command is never held: the period gets the safe
    torque, recomputed from the state at its start, and the state is marked. A run of such
    periods is a *stall*, recorded at its end as a ``stall`` event (start, length, cause:
    ``plant`` if it began while the plant was catching up after being late itself, else
    ``controller``); a stall longer than ``command_timeout_s`` is also announced when it
    crosses that length (``command_timeout``, then ``commands_resumed``).

Divergence ends the run (``diverged`` event, exit code 3). The ``finished`` event carries the
counts and, in real time, the timing statistics.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from exo_dynamics.errors import ParameterError

from .plant import SteppedPlant

#: Exit codes of the plant (and of ``exo-bringup`` for a run).
EXIT_OK, EXIT_ERROR, EXIT_DIVERGED = 0, 1, 3
#: Real time, the result: a run sustained its rate if it achieved at least this share of it ...
SUSTAINED_RATE_SHARE = 0.95
#: ... and at most this share of its periods were caught up late, or ran on the safe torque.
SUSTAINED_LATE_SHARE = 0.05


#: Real time: the first ticks that came late, kept for the ``finished`` event (where in the run).
LATE_TICKS_KEPT = 64
#: Real time: how early the state at t = 0 goes out, s (rounded up to whole periods; the
#: module docstring says why, docs/realtime.md what was measured: a first answer up to 1.3 ms).
FIRST_STATE_LEAD_S = 0.002


def periods_ended(now: float, epoch_s: float, period_s: float) -> int:
    """Real time: the periods ended by ``now`` (monotonic s), to the nearest: the pacer's ticks
    are on the period boundaries, and half a period of jitter either way is no late period. A
    tick that finds more than one period ended since the last catches the others up late."""
    return int(math.floor((now - epoch_s) / period_s + 0.5))


def next_tick(due: float, now: float, period_s: float) -> float:
    """Real time: the pacer's next tick after the one ``due`` at, served at ``now``: on the same
    phase, the first one after ``now`` (a late tick is followed by the next one due, no burst)."""
    return due + period_s * max(1, math.floor((now - due) / period_s) + 1)


class EndReason(str, enum.Enum):
    """Why a run ended: the ``reason`` of the ``finished`` event (its value, a sentence for people;
    code compares the member)."""

    DONE = "done"
    DIVERGED = "diverged"
    #: no period ran on a command (exit code EXIT_ERROR: a run on the safe torque alone is no result)
    NO_COMMAND_APPLIED = "no command applied: every period ran on the safe torque"
    STOPPED = "stopped by a signal"


#: The end reason of a run in which no period ran on a command (exit code EXIT_ERROR).
NO_COMMAND_APPLIED = EndReason.NO_COMMAND_APPLIED


class Mode(enum.Enum):
    LOCKSTEP = "lockstep"
    REALTIME = "realtime"


class Shortfall(enum.Enum):
    """Why a real-time run did not sustain its rate (the ``finished`` event's ``shortfalls``, one
    per ``not_sustained`` reason; exo-analyze reads these, never the sentences)."""

    RATE = "rate"                    # achieved below SUSTAINED_RATE_SHARE of the rate
    LATE_PERIODS = "late_periods"    # more than SUSTAINED_LATE_SHARE of the periods caught up late
    SAFE_TORQUE = "safe_torque"      # more than SUSTAINED_LATE_SHARE of the periods on the safe torque


class SafeTorque(enum.Enum):
    """The torque applied when no valid command is there: ``zero`` or ``damping`` (-d qd)."""

    ZERO = "zero"
    DAMPING = "damping"


@dataclass(frozen=True)
class SteppingSettings:
    """How the plant advances (see the module docstring).

    Attributes
    ----------
    mode : Mode
    command_timeout_s : float
        Lock-step: wall time without the answer, the controller gone, before the safe torque;
        real time: stall length announced as ``command_timeout``. s.
    first_command_timeout_s : float
        Lock-step: the same for the first state of the run (the controller's first answer can
        take a while on a loaded machine: lazy imports, first law evaluation, discovery), s.
    live_command_timeout_s : float
        Lock-step: wall time without the answer while the controller is alive before the safe
        torque (a controller that lives but never answers), s. Long: load never reaches it.
    max_command_age : int
        Real time: the oldest answer (in periods) still applied.
    safe_torque : SafeTorque
    safe_damping : float
        N m s/rad, for ``SafeTorque.DAMPING``.
    record_window : int
        Lock-step flow control: the most states published and not yet acknowledged by the
        recorder (0: no flow control).
    record_timeout_s : float
        Wall time the plant waits for a silent recorder before going on without it, s.
    clock_period_ns : int
        Lock-step: /clock is published when the simulated time is a multiple of this (0: every
        period), and at the last state.
    stall_event_min_periods : int
        Real time: stalls shorter than this are counted but get no event of their own.
    """

    mode: Mode = Mode.LOCKSTEP
    command_timeout_s: float = 0.5
    first_command_timeout_s: float = 30.0
    live_command_timeout_s: float = 30.0
    max_command_age: int = 1
    safe_torque: SafeTorque = SafeTorque.DAMPING
    safe_damping: float = 20.0
    record_window: int = 0
    record_timeout_s: float = 10.0
    clock_period_ns: int = 10_000_000
    stall_event_min_periods: int = 2

    def __post_init__(self) -> None:
        for name in ("command_timeout_s", "first_command_timeout_s", "live_command_timeout_s", "record_timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"{name}: expected a finite number of seconds > 0, got {v!r}")
        for name in ("max_command_age", "record_window", "clock_period_ns", "stall_event_min_periods"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise ParameterError(f"{name}: expected an integer >= 0, got {v!r}")
        if not (math.isfinite(self.safe_damping) and self.safe_damping >= 0):
            raise ParameterError(f"safe_damping: expected a finite damping >= 0 N m s/rad, got {self.safe_damping!r}")


class Sink(Protocol):
    """Where the stepper's output goes (the plant node publishes it)."""

    def state(self, stamp_ns: int, names, position, velocity, effort, safe: bool) -> None: ...

    def clock(self, stamp_ns: int) -> None: ...

    def event(self, kind: str, t_s: float, **data) -> None: ...


@dataclass
class _Stall:
    start_k: int
    cause: str
    announced: bool = False


@dataclass
class Stats:
    """What happened in a run (the ``finished`` event)."""

    steps: int = 0
    safe_steps: int = 0
    bad_commands: int = 0
    stale_commands: int = 0
    duplicate_commands: int = 0
    recorder_waits: int = 0
    recorder_wait_s: float = 0.0
    ticks: int = 0
    tick_errors_s: list = field(default_factory=list)
    late_periods: int = 0
    late_ticks: list = field(default_factory=list)  # (t_s of the plant at the tick, periods caught up late)
    stalls: int = 0
    longest_stall_periods: int = 0
    latencies_s: list = field(default_factory=list)
    answered: int = 0
    command_timeouts: int = 0


class Stepper:
    """The plant's stepping protocol (lock-step or real time) around a :class:`SteppedPlant`.

    Parameters
    ----------
    plant : SteppedPlant
    settings : SteppingSettings
    sink : Sink
    end_k : int
        The last period: the run ends once the state of period ``end_k`` is out.
    epoch_ns : int
        Stamp of t = 0 (the reference's time origin), ns.
    epoch_s : float, optional
        Real time: the monotonic time of t = 0, s (the caller converts the wall-clock epoch).
    flow_control : bool
        Lock-step: a recorder acknowledges what it has written (``record_window`` applies).
    """

    def __init__(self, plant: SteppedPlant, settings: SteppingSettings, sink: Sink, end_k: int,
                 epoch_ns: int = 0, epoch_s: float = 0.0, flow_control: bool = False):
        self.plant = plant
        self.s = settings
        self.sink = sink
        self.end_k = int(end_k)
        self.epoch_ns = int(epoch_ns)
        self.epoch_s = float(epoch_s)
        self.period_ns = plant.period_ns
        self.period_s = plant.period_ns * 1e-9
        self.flow_control = bool(flow_control) and settings.record_window > 0 and settings.mode is Mode.LOCKSTEP
        self.stats = Stats()
        self.started = False
        self.finished = False
        self.exit_code = EXIT_OK
        self.end_reason: EndReason | None = None
        # lock-step
        self._awaiting_since: float | None = None   # wall time the current state went out
        self._answer: np.ndarray | None = None       # its answer, held back by flow control
        self._degraded = False                        # stepping on the safe torque (no answers)
        self._degraded_next = 0.0                     # wall time of the next safe step
        self._controller_alive = False                # what the node last observed (on_controller)
        self._acked_k = -1                            # newest state the recorder has written
        self._blocked_since: float | None = None
        self._draining = False                        # the last state is out, waiting for the recorder
        self._drain_since = 0.0
        # real time
        self._cmd: np.ndarray | None = None
        self._cmd_k = -1                              # the state the latest command answers
        self._published_s: dict[int, float] = {}      # state -> wall time it went out
        self._stall: _Stall | None = None
        self._last_tick: float | None = None
        self._first_lead = math.ceil(FIRST_STATE_LEAD_S / self.period_s - 1e-9)  # periods
        self.max_command_age = settings.max_command_age  # real time; the node may lower it (law)

    # ------------------------------------------------------------------ helpers
    @property
    def k(self) -> int:
        return self.plant.k

    def stamp_ns(self, k: int | None = None) -> int:
        return self.epoch_ns + (self.plant.k if k is None else k) * self.period_ns

    def _k_of_stamp(self, stamp_ns: int) -> int | None:
        d = stamp_ns - self.epoch_ns
        return d // self.period_ns if d % self.period_ns == 0 else None

    @property
    def needs_pacer(self) -> bool:
        """True while the caller must call :meth:`on_timer` every period (real time, or
        lock-step on the safe torque); otherwise a slow watchdog call (every few 10 ms) does."""
        return not self.finished and (self.s.mode is Mode.REALTIME or self._degraded)

    def pacer_delay(self, now: float) -> float:
        """Real time: seconds from ``now`` to the next period boundary of the run (epoch + k
        period), 0 in lock-step. A periodic timer started then ticks on the boundaries, which is
        where :meth:`on_timer` rounds a tick to (the periods ended by then, to the nearest): half a
        period of jitter either way is no late period. A timer started at an arbitrary phase near
        half a period had counted jitter of a few us as periods caught up late."""
        if self.s.mode is not Mode.REALTIME:
            return 0.0
        return (self.epoch_s - now) % self.period_s

    def safe_torque(self) -> np.ndarray:
        if self.s.safe_torque is SafeTorque.ZERO:
            return np.zeros(6)
        return -self.s.safe_damping * self.plant.qda

    def _event(self, kind: str, **data) -> None:
        self.sink.event(kind, self.plant.t, **data)

    def _publish(self, safe: bool, now: float) -> None:
        names, pos, vel, eff = self.plant.joint_state()
        ns = self.stamp_ns()
        self.sink.state(ns, names, pos, vel, eff, safe)
        if self.s.mode is Mode.LOCKSTEP:
            cp = self.s.clock_period_ns
            if cp <= 0 or self.plant.t_ns % cp == 0 or self.plant.k >= self.end_k:
                self.sink.clock(ns)
        else:
            self._published_s[self.plant.k] = now

    def _advance(self, tau: np.ndarray, safe: bool, now: float) -> bool:
        """One period under ``tau``; publish the new state; False if the run ended."""
        if not self.plant.advance(tau):
            self._event("diverged", diverged_at_s=self.plant.diverged_at_s)
            self._finish(now, EXIT_DIVERGED, EndReason.DIVERGED)
            return False
        self.stats.steps += 1
        if safe:
            self.stats.safe_steps += 1
        self._publish(safe, now)
        if self.plant.k >= self.end_k:
            if self.flow_control and self._acked_k < self.plant.k:
                self._draining = True  # hold the end until the recorder has the last state
                self._drain_since = now
            else:
                self._finish(now, EXIT_OK, EndReason.DONE)
            return False
        return True

    def set_max_command_age(self, periods: int) -> None:
        """Real time: the oldest answer (periods) applied from now on (the plant node lowers it to
        the running law's safe age, :func:`exo_study.workspace_stability.safe_command_age_periods`)."""
        if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 0:
            raise ParameterError(f"max_command_age: expected an integer >= 0, got {periods!r}")
        self.max_command_age = int(periods)

    # ------------------------------------------------------------------ inputs
    def start(self, now: float) -> None:
        """Lock-step: publish the first state. Real time: nothing until the epoch (on_timer)."""
        if self.started:
            return
        self.started = True
        self.run_start_s = now
        if self.s.mode is Mode.LOCKSTEP:
            self._publish(False, now)
            self._awaiting_since = now
        if self.end_k <= 0 and self.s.mode is Mode.LOCKSTEP:
            self._finish(now, EXIT_OK, EndReason.DONE)

    def on_controller(self, alive: bool, now: float) -> None:
        """Whether the controller is alive, as the node observes it (lock-step: an alive
        controller's answer is waited for up to ``live_command_timeout_s``; see the module
        docstring). Until the first call the controller counts as not known to be alive."""
        alive = bool(alive)
        if alive == self._controller_alive:
            return
        self._controller_alive = alive
        if not alive and self.started and not self.finished and self.s.mode is Mode.LOCKSTEP:
            self.on_timer(now)  # a wait already longer than the gone controller's timeout ends now

    def answer_timeout_s(self) -> float:
        """Lock-step: how long the current state waits for its answer (wall time, s)."""
        if self._controller_alive:
            return self.s.live_command_timeout_s
        return self.s.command_timeout_s if self.stats.answered else self.s.first_command_timeout_s

    def on_bad_command(self) -> None:
        self.stats.bad_commands += 1

    def on_command(self, stamp_ns: int | None, tau, now: float) -> None:
        """A command arrived: ``tau`` (6,) in model joint order, answering the state stamped
        ``stamp_ns`` (None: a command without a stamp, taken as answering the current state)."""
        if self.finished or not self.started:
            return
        tau = np.asarray(tau, dtype=float)
        if self.s.mode is Mode.LOCKSTEP:
            self._lockstep_command(stamp_ns, tau, now)
        else:
            self._realtime_command(stamp_ns, tau, now)

    def on_progress(self, acked_stamp_ns: int, now: float) -> None:
        """The recorder has written every state up to the one stamped ``acked_stamp_ns``."""
        k = (int(acked_stamp_ns) - self.epoch_ns) // self.period_ns
        if k <= self._acked_k:
            return
        self._acked_k = k
        if self.finished or not self.flow_control:
            return
        self._unblock(now)

    def on_watchdog(self, now: float) -> None:
        """The slow watchdog's call (every few 10 ms, at its own phase).

        Lock-step: what :meth:`on_timer` does (the answer's timeout, the recorder's, the
        periods on the safe torque). Real time: nothing, as the pacer's ticks on the period
        boundaries do it all (stalls and timeouts included). A tick at the watchdog's phase
        rounds to the nearest boundary: it would integrate a period up to half of it early,
        on the safe torque if that period's answer is not in yet, publish the next state
        before its time, and count a period error of up to half a period.
        """
        if self.s.mode is Mode.REALTIME:
            return
        self.on_timer(now)

    def on_timer(self, now: float) -> None:
        """Pacing tick (real time, and lock-step on the safe torque), or the watchdog's in
        lock-step (:meth:`on_watchdog`)."""
        if self.finished or not self.started:
            return
        if self.s.mode is Mode.REALTIME:
            self._realtime_tick(now)
            return
        if self._draining:
            if now - self._drain_since > self.s.record_timeout_s:
                self._event("recorder_stalled", waited_s=now - self._drain_since,
                            acked_step=self._acked_k, step=self.plant.k)
                self.flow_control = False
                self._finish(now, EXIT_OK, EndReason.DONE)
            return
        if self.flow_control and self._blocked_since is not None:
            if now - self._blocked_since > self.s.record_timeout_s:
                self._event("recorder_stalled", waited_s=now - self._blocked_since,
                            acked_step=self._acked_k, step=self.plant.k)
                self.flow_control = False
                self._unblock(now)
            return
        if self._degraded:
            while not self.finished and self._degraded and now >= self._degraded_next:
                self._degraded_next += self.period_s
                if self._blocked():
                    self._degraded_next -= self.period_s  # this period waits for the recorder
                    if self._blocked_since is None:
                        self._blocked_since = now
                    return
                if not self._advance(self.safe_torque(), True, now):
                    return
            return
        timeout = self.answer_timeout_s()
        if self._awaiting_since is not None and now - self._awaiting_since > timeout:
            self._degraded = True
            self._degraded_next = now
            self.stats.command_timeouts += 1
            self._event("command_timeout", step=self.plant.k, timeout_s=timeout,
                        waited_s=now - self._awaiting_since, controller_alive=self._controller_alive,
                        safe_torque=self.s.safe_torque.value)
            self.on_timer(now)

    def abort(self, now: float, reason: EndReason = EndReason.STOPPED) -> None:
        """End the run early (a stop signal): the ``finished`` event says why."""
        if not self.finished:
            self._finish(now, EXIT_OK, EndReason(reason))

    # ------------------------------------------------------------------ lock-step
    def _blocked(self) -> bool:
        # stepping publishes state k + 1: at most record_window states out and unacknowledged
        return self.flow_control and self.plant.k + 1 - self._acked_k > self.s.record_window

    def _unblock(self, now: float) -> None:
        if self._draining:
            if not self.flow_control or self._acked_k >= self.plant.k:
                self._finish(now, EXIT_OK, EndReason.DONE)
            return
        if self._blocked_since is not None and not self._blocked():
            self.stats.recorder_waits += 1
            self.stats.recorder_wait_s += now - self._blocked_since
            self._blocked_since = None
            if self._degraded:  # the safe-torque pace restarts now, no burst for the wait
                self._degraded_next = max(self._degraded_next, now)
        if self._answer is not None and not self._blocked():
            tau, self._answer = self._answer, None
            self._step_with(tau, now)

    def _lockstep_command(self, stamp_ns, tau, now) -> None:
        k = self.plant.k if stamp_ns is None else self._k_of_stamp(stamp_ns)
        if k != self.plant.k:
            self.stats.stale_commands += 1  # the answer to another state: never applied here
            if self._degraded and k is not None and k < self.plant.k:
                # the controller is back (answering a state that went by meanwhile): hand-shake
                # again; its answer to the current state follows (it keeps only the latest state)
                self._degraded = False
                self._awaiting_since = now
                self._event("commands_resumed", step=self.plant.k)
            return
        if self._draining:
            return  # the last state's answer: the run is over
        if self._awaiting_since is None and not self._degraded:
            self.stats.duplicate_commands += 1  # this state is answered already
            return
        self.stats.answered += 1
        if self._degraded:
            self._degraded = False
            self._event("commands_resumed", step=self.plant.k)
        self._awaiting_since = None
        if self._blocked():
            self._answer = tau
            if self._blocked_since is None:
                self._blocked_since = now
            return
        self._step_with(tau, now)

    def _step_with(self, tau, now) -> None:
        if self._advance(tau, False, now):
            self._awaiting_since = now

    # ------------------------------------------------------------------ real time
    def _realtime_command(self, stamp_ns, tau, now) -> None:
        k = self.plant.k if stamp_ns is None else self._k_of_stamp(stamp_ns)
        if k is None or k > self.plant.k:
            self.stats.stale_commands += 1  # answers no state of this run
            return
        if k <= self._cmd_k:
            if k == self._cmd_k:
                self.stats.duplicate_commands += 1
            else:
                self.stats.stale_commands += 1  # older than the one in hand
            return
        self._cmd, self._cmd_k = tau, k
        self.stats.answered += 1
        sent = self._published_s.pop(k, None)
        if sent is not None:
            self.stats.latencies_s.append(now - sent)

    def _realtime_tick(self, now: float) -> None:
        due = periods_ended(now, self.epoch_s, self.period_s)
        st = self.stats
        if self._last_tick is None:  # the first tick at or after FIRST_STATE_LEAD_S before the epoch
            if due < -self._first_lead:
                return
            self._last_tick = now
            self.run_start_s = max(now, self.epoch_s)
            st.ticks += 1
            self._publish(False, now)
            if self.end_k <= 0:
                self._finish(now, EXIT_OK, EndReason.DONE)
            return
        st.tick_errors_s.append(now - self._last_tick - self.period_s)
        self._last_tick = now
        st.ticks += 1
        # periods of this run only: a plant that starts late must not count periods past its end
        behind = min(due, self.end_k) - self.plant.k
        if behind <= 0:
            return
        late = behind > 1
        st.late_periods += behind - 1
        if late and len(st.late_ticks) < LATE_TICKS_KEPT:
            st.late_ticks.append((round(self.plant.k * self.period_s, 9), behind - 1))
        for _ in range(behind):
            fresh = self._cmd is not None and self.plant.k - self._cmd_k <= self.max_command_age
            if fresh:
                self._end_stall(now)
                tau = self._cmd
            else:
                self._begin_stall("plant" if late else "controller", now)
                tau = self.safe_torque()
            if not self._advance(tau, not fresh, now):
                self._end_stall(now)
                return

    def _begin_stall(self, cause: str, now: float) -> None:
        if self._stall is None:
            self._stall = _Stall(self.plant.k, cause)
        elif not self._stall.announced and (self.plant.k - self._stall.start_k) * self.period_s >= self.s.command_timeout_s:
            self._stall.announced = True
            self.stats.command_timeouts += 1
            self._event("command_timeout", step=self.plant.k, timeout_s=self.s.command_timeout_s,
                        safe_torque=self.s.safe_torque.value)

    def _end_stall(self, now: float) -> None:
        stall, self._stall = self._stall, None
        if stall is None:
            return
        n = self.plant.k - stall.start_k
        self.stats.stalls += 1
        self.stats.longest_stall_periods = max(self.stats.longest_stall_periods, n)
        if n >= self.s.stall_event_min_periods or stall.announced:
            self._event("stall", start_s=stall.start_k * self.period_s, length_s=n * self.period_s,
                        periods=n, cause=stall.cause)
        if stall.announced:
            self._event("commands_resumed", step=self.plant.k)

    # ------------------------------------------------------------------ the end
    def summary(self, now: float) -> dict:
        """The ``finished`` event's data."""
        st = self.stats
        wall = max(now - getattr(self, "run_start_s", now), 0.0)
        out = {"reason": self.end_reason.value if self.end_reason is not None else None,
               "steps": st.steps, "safe_steps": st.safe_steps,
               "bad_commands": st.bad_commands, "stale_commands": st.stale_commands,
               "duplicate_commands": st.duplicate_commands, "command_timeouts": st.command_timeouts, "wall_s": wall,
               "steps_per_wall_s": st.steps / wall if wall > 0 else 0.0}
        if self.s.mode is Mode.LOCKSTEP:
            out.update(recorder_waits=st.recorder_waits, recorder_wait_s=st.recorder_wait_s,
                       flow_control=self.flow_control)
            return out
        err = np.abs(np.asarray(st.tick_errors_s)) * 1e6
        lat = np.asarray(st.latencies_s) * 1e3
        published = st.steps + 1 if st.ticks else 0

        def pct(a, p):
            return float(np.percentile(a, p)) if a.size else None

        achieved = (published - 1) / wall if wall > 0 and published > 1 else 0.0
        requested = 1.0 / self.period_s
        periods = max(st.steps, 1)
        reasons = []  # what says the machine did not sustain the rate (never a silent degradation)
        shortfalls = []  # the same, typed
        if published > 1 and achieved < SUSTAINED_RATE_SHARE * requested:
            reasons.append(f"achieved {achieved:.0f} Hz of {requested:g} Hz")
            shortfalls.append(Shortfall.RATE.value)
        if st.late_periods > SUSTAINED_LATE_SHARE * periods:
            reasons.append(f"{st.late_periods} of {st.steps} periods caught up late")
            shortfalls.append(Shortfall.LATE_PERIODS.value)
        if st.safe_steps > SUSTAINED_LATE_SHARE * periods:
            reasons.append(f"{st.safe_steps} of {st.steps} periods on the safe torque")
            shortfalls.append(Shortfall.SAFE_TORQUE.value)
        out.update(requested_rate_hz=requested, sustained=not reasons, not_sustained=reasons,
                   shortfalls=shortfalls, safe_torque_share=st.safe_steps / periods,
                   late_share=min(st.late_periods, st.steps) / periods)
        out.update(achieved_rate_hz=achieved,
                   period_error_us_p50=pct(err, 50), period_error_us_p99=pct(err, 99),
                   period_error_us_max=float(err.max()) if err.size else None,
                   missed_periods=st.late_periods, late_ticks=[list(x) for x in st.late_ticks],
                   stalls=st.stalls,
                   longest_stall_periods=st.longest_stall_periods,
                   latency_ms_p50=pct(lat, 50), latency_ms_p99=pct(lat, 99),
                   latency_ms_max=float(lat.max()) if lat.size else None,
                   states_answered=st.answered, states_unanswered=published - st.answered,
                   max_command_age=self.max_command_age)
        return out

    def _finish(self, now: float, code: int, reason: EndReason) -> None:
        if code == EXIT_OK and self.stats.steps > 0 and self.stats.safe_steps == self.stats.steps:
            # the controller never acted: a run on the safe torque alone is no result (#21)
            code, reason = EXIT_ERROR, NO_COMMAND_APPLIED
        self.finished = True
        self.exit_code = code
        self.end_reason = reason
        self._draining = False
        self._event("finished", **self.summary(now))
