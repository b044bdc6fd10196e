"""Metrics from recorded bags: the same numbers as the offline runner, from the recorded streams.

Streams (topic names are options, defaults the stack's):

- desired: ``/desired_joint_states`` (JointState, 100 Hz): q_d;
- measured: ``/joint_states`` (JointState, control rate): q and the applied torque (effort);
- ``/exo_sim/events``: the gait player's ``desired_stream`` event (cycle duration, phase-0 time,
  cycles: to split the run into gait cycles; bags of earlier versions carry them in a latched
  ``/gait_reference`` message instead, also read), start settings, command timeouts, divergence.

Time grid: every metric is evaluated at the **desired stream's sample times** (its header
stamps; 100 Hz, the paper's 0.01 s), over [0, T) of each cycle. The measured state at a grid
time is the state with exactly that stamp (lock-step runs) or, when stamps differ (real-time
runs, other recorders), the linear interpolation between the two states around it, if they are
at most ``max_gap_s`` apart; otherwise the sample is a gap and is reported. The torque at a grid
time t is the torque applied from t on: our plant's ``effort`` is the torque held over the
control period that *ended* at the stamp (settings ``effort_convention``, an
:class:`exo_study.protocol.EffortConvention` value; older bags carry an English sentence, also
read), so it is read from the state stamped t + 1/control_rate; for a bag without a known
convention the effort at t is used (``effort_lag_s`` overrides). Metrics are then those of :mod:`exo_study.metrics`, per cycle.

Damaged input (missing topics, gaps, a truncated file, unknown types, no matching streams)
never raises: what is missing goes into ``problems`` and whatever can be analysed is.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_dynamics.errors import ExoError
from exo_dynamics.joints import JOINT_NAMES, model_rate_to_clinical_deg, model_to_clinical_deg
from exo_ros_common.frames import Frame

from exo_study.experiment import Trace, TraceKey, TrialRow
from exo_study.metrics import trial_metrics
from exo_study.protocol import EffortConvention


@dataclass(frozen=True)
class CycleRow(TrialRow):
    """One gait cycle of a bag: a :class:`~exo_study.experiment.TrialRow` (``trial`` = the cycle)
    plus where it comes from and how complete it is."""

    bag: str = ""
    cycle: int = 0
    samples: int = 0
    coverage: float = 0.0
    safe_torque_samples: int = 0
    #: the metrics over the commanded samples only (None if the cycle had no safe-torque sample:
    #: then they are the metrics)
    metrics_commanded: object | None = None

    COMMANDED_KEYS = ("rmse_deg", "max_error_deg", "sse_deg", "torque_rms_nm")

    def to_dict(self) -> dict:
        head = self._head()
        out = {"bag": self.bag, **{k: head[k] for k in ("condition", "subject", "speed_m_s",
                                                        "trajectory", "period_s", "controller",
                                                        "mode", "hold", "control_rate_hz", "trial")},
               "cycle": self.cycle, "seed": self.seed, "samples": self.samples,
               "coverage": self.coverage, "safe_torque_samples": self.safe_torque_samples}
        out.update(self._tail())
        m = self.metrics_commanded if self.metrics_commanded is not None else self.metrics
        for k in self.COMMANDED_KEYS:
            out[f"commanded_{k}"] = None if m is None else getattr(m, k)
        return out


@dataclass(frozen=True)
class Topics:
    """Topic names the analysis reads."""

    state: str = "/joint_states"
    desired: str = "/desired_joint_states"
    reference: str = "/gait_reference"   # earlier versions' bags only
    events: str = "/exo_sim/events"
    controller_state: str = "/exo_controller/controller_state"


@dataclass
class BagRun:
    """What one bag holds, decoded, plus everything found wrong with it."""

    path: Path
    settings: dict
    period_s: float | None = None
    stream: object | None = None  # exo_gait_player.stream.DesiredStream, when the bag has the event
    epoch_ns: int = 0
    cycles: int | None = None
    state: object | None = None
    desired: object | None = None
    events: list = field(default_factory=list)
    problems: list = field(default_factory=list)
    truncated: bool = False
    #: the controller state's torque split (:class:`TorqueParts`), when the bag has it
    parts: object | None = None


@dataclass(frozen=True)
class TorqueParts:
    """The controller's feed-forward and feedback parts of the torque applied from each stamp on
    (``stamp_ns`` (M,), ``feedforward``, ``feedback`` (M, 6) N m, joint order JOINT_NAMES), from
    the controller state (:class:`exo_ros_common.topics.ControllerStatePoint`)."""

    stamp_ns: np.ndarray
    feedforward: np.ndarray
    feedback: np.ndarray


def _torque_parts(messages, topic: str, problems: list) -> TorqueParts | None:
    """The split of every controller state that carries it (older bags: none, None)."""
    from exo_bag.cdr import decode_joint_trajectory
    from exo_ros_common.topics import ControllerStatePoint as Pt

    stamps, ff, fb = [], [], []
    bad = 0
    for _, data in messages:
        try:
            msg = decode_joint_trajectory(data)
        except ExoError:
            bad += 1
            continue
        if len(msg.points) <= Pt.OUTPUT_FEEDBACK:
            continue  # a controller state without the parts (an earlier version's)
        try:
            order = [msg.joint_names.index(j) for j in JOINT_NAMES]
            a = msg.points[Pt.OUTPUT_FEEDFORWARD]["effort"][order]
            b = msg.points[Pt.OUTPUT_FEEDBACK]["effort"][order]
        except (ValueError, IndexError):
            bad += 1
            continue
        stamps.append(msg.stamp_ns)
        ff.append(a)
        fb.append(b)
    if bad:
        problems.append(f"{topic}: {bad} controller state(s) unreadable or without the six joints; left out")
    if not stamps:
        return None
    st = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(st, kind="stable")
    keep = np.r_[True, np.diff(st[order]) != 0]
    order = order[keep]
    return TorqueParts(st[order], np.asarray(ff)[order], np.asarray(fb)[order])


def _settings(summary) -> dict:
    s = dict(summary.settings or {})
    if "settings_json" in s:
        try:
            typed = json.loads(s["settings_json"])
        except (json.JSONDecodeError, RecursionError):
            typed = None
        if isinstance(typed, dict):
            s = {**s, **typed}
    return s


def _controller_problems(run: BagRun) -> None:
    """What the controller says it skipped, held or left unanswered (its ``controller_summary``
    event), when it lost the desired stream, and a real-time run that did not sustain its rate
    (the plant's ``finished`` event)."""
    for e in run.events:
        if e.get("event") == "finished" and e.get("sustained") is False:
            reasons = e.get("not_sustained") or []
            run.problems.append("real time NOT sustained: " + "; ".join(str(r) for r in reasons)
                                + " (the machine could not keep the rate: see the calibration event)")
        if e.get("event") == "desired_stream_lost":
            run.problems.append(f"the controller lost the desired stream at t = "
                                f"{(_number(e.get('stamp_ns'), 0) - run.epoch_ns) * 1e-9:.3f} s (no command until "
                                f"samples covered the states again)")
        if e.get("event") != "controller_summary":
            continue
        said = {k: e.get(k) for k in ("held_states", "unanswered_states", "rejected_samples", "bad_states")}
        said = {k: v for k, v in said.items() if isinstance(v, int) and v > 0}
        if said:
            run.problems.append("controller: " + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in said.items())
                                + " (held: a state answered on the newest desired sample, the stream late)")


def _stream_of(run: BagRun, legacy_references, legacy_topic: str) -> None:
    """The run's cycle duration, phase-0 time and cycles: from the first valid ``desired_stream``
    event, else (earlier versions' bags) the first valid latched reference message."""
    from exo_gait_player.reference import decode_broadcast
    from exo_gait_player.stream import EVENT, DesiredStream

    streams = [e for e in run.events if e.get("event") == EVENT]
    for i, event in enumerate(streams):
        try:
            stream = DesiredStream.from_event(event)
        except ExoError as exc:
            run.problems.append(f"desired_stream event {i + 1} of {len(streams)} ignored: {exc}")
            continue
        if run.stream is None:
            run.stream, run.period_s, run.epoch_ns, run.cycles = stream, stream.period_s, stream.epoch_ns, stream.cycles
        else:
            run.problems.append(f"desired_stream event {i + 1} of {len(streams)} ignored: the first valid one "
                                f"is used")
    if run.stream is not None:
        return
    from exo_bag.cdr import decode_string

    for i, (_, data) in enumerate(legacy_references):  # the first valid one
        try:
            reference, epoch_ns, cycles = decode_broadcast(decode_string(data))
        except ExoError as exc:
            run.problems.append(f"reference {i + 1} of {len(legacy_references)} on {legacy_topic} unreadable, "
                                f"ignored: {exc}")
            continue
        if run.period_s is None:
            run.period_s, run.epoch_ns, run.cycles = float(reference.period), epoch_ns, cycles
        else:
            run.problems.append(f"reference {i + 1} of {len(legacy_references)} on {legacy_topic} ignored: the "
                                f"first valid one is used")
    if run.period_s is None:
        run.problems.append(f"no desired_stream event (nor a reference on {legacy_topic}): the whole run is "
                            f"one cycle")


def load_bag(path, topics: Topics = Topics()) -> BagRun:
    """Read a bag directory or ``.mcap`` (complete or truncated) into a :class:`BagRun`."""
    from exo_bag.writer import BagError
    from exo_bag.reader import read_bag
    from exo_bag.cdr import decode_string

    path = Path(path)
    try:
        bag = read_bag(path, [topics.state, topics.desired],
                       raw_topics=[topics.reference, topics.events, topics.controller_state])
    except (BagError, OSError) as exc:
        return BagRun(path, {}, problems=[f"cannot read the bag: {exc}"])
    run = BagRun(path, _settings(bag.summary), truncated=bag.summary.truncated)
    for p in bag.summary.problems:
        if p.kind == "unknown_type":
            continue  # String topics are read raw here; other types are not needed
        run.problems.append(f"{p.kind}: {p.detail}")
    run.state = bag.topics.get(topics.state)
    run.desired = bag.topics.get(topics.desired)
    for topic, what in ((topics.state, "measured state"), (topics.desired, "desired trajectory")):
        if topic not in bag.topics:
            run.problems.append(f"missing stream: no {what} messages on {topic}")
    for _, data in bag.raw.get(topics.events, []):
        try:
            event = json.loads(decode_string(data))
        except (ExoError, json.JSONDecodeError, RecursionError) as exc:
            run.problems.append(f"event on {topics.events} unreadable: {exc}")
            continue
        if isinstance(event, dict) and isinstance(event.get("event"), str):
            run.events.append(event)
        else:
            run.problems.append(f"event on {topics.events} ignored: expected a JSON object with an "
                                f"'event' name, got {str(event)[:80]}")
    _stream_of(run, bag.raw.get(topics.reference, []), topics.reference)
    run.parts = _torque_parts(bag.raw.get(topics.controller_state, []), topics.controller_state, run.problems)
    _controller_problems(run)
    recording = [e for e in run.events if e.get("event") == "recording"]
    if recording and isinstance(recording[-1].get("topics"), dict):
        lost = {t: c.get("lost") for t, c in recording[-1]["topics"].items()
                if isinstance(c, dict) and c.get("lost")}
        if lost:
            run.problems.append(f"the recorder lost {sum(lost.values())} message(s) (publishers' sequence numbers): "
                            + ", ".join(f"{t} {n}" for t, n in lost.items()))
    fin = [e for e in run.events if e.get("event") == "finished" and "steps" in e]
    if fin and run.state is not None:
        published = int(_number(fin[-1].get("steps"), -1)) + 1
        if published > run.state.count:
            run.problems.append(f"{run.state.topic}: {published - run.state.count} of the {published} states the "
                            f"plant published are not in the bag")
    return run


def _joint_arrays(data, what: str, problems: list):
    """(position, velocity, effort) of JOINT_NAMES, each (N, 6), whatever each message's order.

    A message lacking one of the joints gets NaN there (and is left out of the metrics).
    """
    n = data.count
    out = [np.full((n, 6), np.nan) for _ in range(3)]
    fields = (data.position, data.velocity, data.effort)
    if isinstance(data.names, list):  # the name list changes between messages
        groups: dict[tuple, list[int]] = {}
        for i, names in enumerate(data.names):
            groups.setdefault(tuple(names), []).append(i)
        problems.append(f"{what}: {len(groups)} different joint-name lists; columns matched by name")
    else:
        groups = {tuple(data.names): list(range(n))}
    incomplete = 0
    for names, rows in groups.items():
        rows = np.asarray(rows)
        cols = [names.index(j) if j in names else -1 for j in JOINT_NAMES]
        if -1 in cols:
            incomplete += len(rows)
        for j, c in enumerate(cols):
            if c >= 0:
                for dst, src in zip(out, fields):
                    if src.shape[1] > c:
                        dst[rows, j] = src[rows, c]
    if incomplete:
        missing = sorted({j for names in groups for j in JOINT_NAMES if j not in names})
        problems.append(f"{what}: {incomplete} message(s) without joint(s) {missing}; left out")
    return out


def _at(stamps: np.ndarray, values: np.ndarray, t: np.ndarray, max_gap_ns: int):
    """values at times t: exact stamp, else linear between neighbours at most max_gap apart.

    Returns (values (len(t), 6), ok (len(t),) bool).
    """
    out = np.full((len(t), values.shape[1]), np.nan)
    if len(stamps) == 0:
        return out, np.zeros(len(t), bool)
    i = np.searchsorted(stamps, t)
    i1 = np.clip(i, 0, len(stamps) - 1)
    exact = stamps[i1] == t
    out[exact] = values[i1[exact]]
    lo = np.clip(i - 1, 0, len(stamps) - 1)
    between = ~exact & (i > 0) & (i < len(stamps))
    between &= (stamps[i1] - stamps[lo]) <= max_gap_ns
    if between.any():
        w = ((t[between] - stamps[lo[between]]) / (stamps[i1[between]] - stamps[lo[between]]))[:, None]
        out[between] = (1 - w) * values[lo[between]] + w * values[i1[between]]
    ok = (exact | between) & np.isfinite(out).all(1)
    return out, ok


def _number(value, default=None):
    """A float from a setting or event field, or ``default`` if it is missing or not a number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return default
    return x if math.isfinite(x) else default


def _run_settings(run: BagRun) -> dict:
    """The bag's settings, completed from the plant's ``started`` and the controller's ``law``
    events (bags recorded without the bringup's settings, e.g. from the launch file)."""
    s = dict(run.settings)
    started = next((e for e in run.events if e.get("event") == "started"), {})
    for key in ("subject", "mode", "control_rate_hz", "seed", "effort_convention"):
        if s.get(key) in (None, "", "None") and started.get(key) is not None:
            s[key] = started[key]
    laws = [e for e in run.events if e.get("event") == "law"]
    if s.get("controller") in (None, "", "None") and laws:
        s["controller"] = laws[0].get("controller")
    return s


@dataclass(frozen=True)
class _Labels:
    """How a bag's rows are labelled (from its settings and events)."""

    controller: str
    subject: str
    speed_m_s: float | None
    control_rate_hz: float
    mode: str
    mode_label: str
    condition: str


def _reading(s: dict, run: BagRun, problems: list):
    """What the run's controller saw and which disturbances acted, from the bag's settings (the
    offline runner's :class:`~exo_study.experiment.Reading`, so exo-analyze prints it as exo-experiment
    does); None for bags without those settings (earlier versions, the launch file)."""
    from exo_control.desired import ReferenceMode
    from exo_sim.disturbances import Disturbances
    from exo_study.experiment import Reading
    from exo_sim.mismatch import ModelMismatch

    mode, d = s.get("reference_mode"), s.get("disturbances")
    if mode is None or not isinstance(d, dict):
        return None
    try:
        reference = ReferenceMode(mode)
        bandwidth = d.get("torque_bandwidth_hz")
        dist = Disturbances(delay_periods=int(d.get("delay_periods") or 0),
                            position_noise_sd_rad=float(d.get("position_noise_sd_rad") or 0.0),
                            velocity_noise_sd_rad_s=float(d.get("velocity_noise_sd_rad_s") or 0.0),
                            noise_seed=int(d.get("noise_seed") or 0),
                            torque_bandwidth_hz=float(bandwidth) if bandwidth else math.inf,
                            armature_kg_m2=tuple(d.get("armature_kg_m2") or (0.0,) * 6),
                            velocity_estimate=bool(d.get("velocity_estimate") or False),
                            velocity_estimate_cutoff_hz=float(d.get("velocity_estimate_cutoff_hz") or math.inf))
        limit = tuple(float(x) for x in ((s.get("gains") or {}).get("torque_limit") or ()))
        mismatch = ModelMismatch.from_dict(s.get("model_mismatch") or {})
    except (ExoError, TypeError, ValueError) as exc:
        problems.append(f"settings: disturbances / reference_mode: {exc}; the rows carry no reading")
        return None
    rate = run.stream.rate_hz if run.stream is not None else 100.0
    return Reading(reference_mode=reference, reference_rate_hz=rate if reference.sampled else None,
                   disturbances=dist, torque_limit_nm=limit if any(limit) else None, model_mismatch=mismatch)


def _labels(s: dict, run: BagRun) -> _Labels:
    controller = str(s.get("controller") or "unknown")
    subject = str(s.get("subject") or run.path.name)
    speed = _number(s.get("speed_m_s"))
    rate = _number(s.get("control_rate_hz"), float("nan"))
    mode = str(s.get("mode") or "unknown")
    mode_label = (f"sampled@{rate:g}Hz" if mode == "lockstep" else
                  f"realtime@{rate:g}Hz" if mode == "realtime" else mode)
    condition = f"{subject} ({speed:g} m/s)" if speed is not None else subject
    return _Labels(controller, subject, speed, rate, mode, mode_label, condition)


@dataclass(frozen=True)
class _Streams:
    """The measured state and the desired grid, sorted by stamp, duplicate stamps dropped.

    ``st`` (N,) stamps in ns, ``q`` and ``tau`` (N, 6) in rad and N m, ``safe`` (N,) True where
    the plant applied its safe torque; ``t_grid`` (G,) desired stamps in ns, ``q_d`` (G, 6) rad.
    """

    st: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    safe: np.ndarray
    t_grid: np.ndarray
    q_d: np.ndarray


def _streams(run: BagRun, problems: list) -> _Streams:
    q, _, tau_all = _joint_arrays(run.state, run.state.topic, problems)
    q_d, _, _ = _joint_arrays(run.desired, run.desired.topic, problems)
    st = run.state.stamp_ns.astype(np.int64)
    order = np.argsort(st, kind="stable")
    st, q, tau_all = st[order], q[order], tau_all[order]
    safe = Frame.mask(run.state.frame_id, Frame.SAFE_TORQUE, len(st))[order]
    dt_d = run.desired.stamp_ns.astype(np.int64)
    dorder = np.argsort(dt_d, kind="stable")
    t_grid, q_d = dt_d[dorder], q_d[dorder]
    for what, stamps in (("desired", t_grid), ("state", st)):
        dups = np.count_nonzero(np.diff(stamps) == 0)
        if dups:
            topic = run.desired.topic if what == "desired" else run.state.topic
            problems.append(f"{topic}: {dups} duplicate stamps ignored")
    keep = np.r_[True, np.diff(t_grid) != 0]
    if run.stream is not None:  # the look-ahead samples past the last cycle are not part of the run
        keep &= t_grid < run.stream.end_ns
    t_grid, q_d = t_grid[keep], q_d[keep]
    keep = np.r_[True, np.diff(st) != 0]
    return _Streams(st[keep], q[keep], tau_all[keep], safe[keep], t_grid, q_d)


def _effort_lag_ns(s: dict, period_ns: float, effort_lag_s: float | None, problems: list) -> int:
    """How much later than t the effort applied from t is stamped (the effort convention)."""
    if effort_lag_s is not None:
        return int(round(effort_lag_s * 1e9))
    if (conv := EffortConvention.from_stored(s.get("effort_convention"))) is not None:
        return int(round(conv.lag_s(period_ns * 1e-9) * 1e9))
    problems.append("effort convention unknown (no settings or start event): the torque at t is "
                    "the effort stamped t; pass --effort-lag if it is the torque of the period before")
    return 0


@dataclass(frozen=True)
class _OnGrid:
    """The measured streams at the desired grid's times (G,): q_at, tau_at (G, 6), safe_at and
    the masks ok_d (desired complete) and ok (everything there); step_ns the grid step."""

    q_at: np.ndarray
    tau_at: np.ndarray
    safe_at: np.ndarray
    ok: np.ndarray
    step_ns: int


def _on_grid(run: BagRun, streams: _Streams, lag_ns: int, gap_ns: int, problems: list) -> _OnGrid:
    st, t_grid, q_d = streams.st, streams.t_grid, streams.q_d
    q_at, ok_q = _at(st, streams.q, t_grid, gap_ns)
    tau_at, ok_t = _at(st, streams.tau, t_grid + lag_ns, gap_ns)
    safe_at = _at(st, streams.safe[:, None].astype(float), t_grid + lag_ns, gap_ns)[0][:, 0] > 0
    ok_d = np.isfinite(q_d).all(1)
    ok = ok_q & ok_t & ok_d
    if len(t_grid) > 1:
        step = int(np.median(np.diff(t_grid)))
        missing = int(np.sum(np.maximum(0, np.round(np.diff(t_grid) / step) - 1)))
        if missing:
            problems.append(f"{run.desired.topic}: {missing} samples missing (gaps in the 100 Hz stream)")
    else:
        step = int(1e7)
    if (~ok_d).any():
        problems.append(f"{run.desired.topic}: {int((~ok_d).sum())} desired samples without the six "
                        f"joint positions; left out")
    if (ok_d & ~(ok_q & ok_t)).any():
        problems.append(f"{int((ok_d & ~(ok_q & ok_t)).sum())} of {len(ok)} grid samples have no measured "
                        f"state or torque within {gap_ns * 1e-6:.1f} ms; left out")
    return _OnGrid(q_at, tau_at, safe_at, ok, step)


@dataclass(frozen=True)
class _RunEvents:
    """From the run's events: when it diverged (s, or None) and the law changes (stamp_ns, law)."""

    diverged_at: float | None
    law_changes: list


def _run_events(run: BagRun, problems: list) -> _RunEvents:
    diverged_at = next((_number(e.get("t_s")) for e in run.events if e.get("event") == "diverged"), None)
    kinds = [e.get("event") for e in run.events]
    if "started" in kinds and "finished" not in kinds and "diverged" not in kinds:
        problems.append("the run has no 'finished' event: it was cut short (recording or plant stopped)")
    timeouts = [e for e in run.events if e.get("event") == "command_timeout"]
    if timeouts:
        problems.append(f"{len(timeouts)} command timeout(s): safe torque applied from "
                        f"t = {_number(timeouts[0].get('t_s'), 0.0):.3f} s")
    law_changes = [(int(_number(e.get("stamp_ns"), 0)), e.get("controller")) for e in run.events
                   if e.get("event") == "law" and e.get("controller")]
    if len({c for _, c in law_changes}) > 1:
        problems.append("the law changed during the run: " + ", ".join(
            f"{c} from t = {(ns - run.epoch_ns) * 1e-9:.3f} s" for ns, c in law_changes))
    return _RunEvents(diverged_at, law_changes)


@dataclass(frozen=True)
class _Cycles:
    """The grid split into gait cycles: period_s T, rel_s (G,) time since the cycles' origin,
    cycle_of (G,) the cycle of each grid sample, count, and the grid step in s."""

    period_s: float
    rel_s: np.ndarray
    cycle_of: np.ndarray
    count: int
    step_s: float
    whole_run: bool

    def expected(self, c: int) -> int:
        """Grid samples cycle c should have: the k dt inside [c T, (c + 1) T)."""
        if self.whole_run:
            return len(self.rel_s)
        T, dt = self.period_s, self.step_s
        return max(1, math.ceil((c + 1) * T / dt - 1e-9) - math.ceil(c * T / dt - 1e-9))


def cycle_index(stamp_ns, epoch_ns: int, period_s: float) -> np.ndarray:
    """The gait cycle of each stamp (int array, the shape of ``stamp_ns``): floor of the time since
    the cycles' origin ``epoch_ns`` over the cycle's period, with 1e-9 of a period's tolerance for
    rounding (a sample on a boundary belongs to the cycle it starts). Every per-cycle split of a
    bag (the metrics here, :mod:`exo_analysis.interaction`) uses it."""
    rel_s = (np.asarray(stamp_ns) - epoch_ns) * 1e-9
    return np.floor(rel_s / float(period_s) + 1e-9).astype(int)


def _cycles(run: BagRun, t_grid: np.ndarray, step_ns: int, problems: list) -> _Cycles:
    if run.period_s is None:  # the whole run is one cycle
        T = (t_grid[-1] - t_grid[0]) * 1e-9 + step_ns * 1e-9
        return _Cycles(T, (t_grid - t_grid[0]) * 1e-9, np.zeros(len(t_grid), int), 1,
                       step_ns * 1e-9, True)
    T = float(run.period_s)
    rel_all = (t_grid - run.epoch_ns) * 1e-9
    cycle_of = cycle_index(t_grid, run.epoch_ns, T)
    seen = int(cycle_of.max()) + 1 if len(cycle_of) else 0
    n_cycles = min(int(run.cycles), seen) if run.cycles else seen
    if run.cycles and run.cycles > seen:
        problems.append(f"{run.cycles - seen} of {run.cycles} cycles have no samples (the run ended early)")
    return _Cycles(T, rel_all, cycle_of, n_cycles, step_ns * 1e-9, False)


def _law_of_cycle(c: int, T: float, controller: str, law_changes: list, epoch_ns: int) -> str:
    """The law of cycle c: the run's, or, if it changed, the active one (``a->b`` if it changed
    during the cycle)."""
    if len(law_changes) <= 1:
        return controller
    start_ns = epoch_ns + int(c * T * 1e9)
    active = [lc for ns, lc in law_changes if ns <= start_ns] or [law_changes[0][1]]
    during = {lc for ns, lc in law_changes if start_ns < ns < start_ns + T * 1e9}
    return active[-1] if not during else "->".join(dict.fromkeys([active[-1], *during]))


def _commanded_metrics(c: int, safe_sel: np.ndarray, err: np.ndarray, tau: np.ndarray,
                       t_c: np.ndarray, T: float, diverged: bool, problems: list):
    """(samples under the safe torque, metrics without them or None) of one cycle's samples."""
    n_safe = int(safe_sel.sum())
    commanded = None
    if n_safe:
        problems.append(f"cycle {c}: {n_safe} samples under the safe torque (no command); "
                        f"commanded_* columns: the metrics without them")
        keep = ~safe_sel
        if keep.any() and not diverged:
            commanded = trial_metrics(err[keep][None], tau[keep][None], t_c[keep], T).row(0)
    return n_safe, commanded


def _parts_at(parts: TorqueParts | None, t_grid: np.ndarray, c: int, problems: list):
    """(feed-forward, feedback) (1, G, 6) of the torque applied from each grid time on, from the
    controller states stamped exactly there; (None, None) without the split or when some grid
    time has none (then noted)."""
    if parts is None:
        return None, None
    ff, ok_f = _at(parts.stamp_ns, parts.feedforward, t_grid, 0)
    fb, ok_b = _at(parts.stamp_ns, parts.feedback, t_grid, 0)
    ok = ok_f & ok_b
    if not ok.all():
        problems.append(f"cycle {c}: the controller state's torque split covers {int(ok.sum())} of {len(ok)} "
                        f"samples (state_every_n not a divisor of the desired grid?); split not reported")
        return None, None
    return ff[None], fb[None]


def analyze_run(run: BagRun, *, effort_lag_s: float | None = None, max_gap_s: float | None = None):
    """Per-cycle metric rows, traces of the first cycle, and the problems found (in ``run``).

    Steps: labels from the settings, the streams sorted (:func:`_streams`), the effort
    convention (:func:`_effort_lag_ns`), the state on the desired grid (:func:`_on_grid`), the
    events (:func:`_run_events`), the gait cycles (:func:`_cycles`), then one row per cycle.

    Returns
    -------
    rows : list of CycleRow
        One per (complete or partial) cycle: the offline runner's row type plus ``bag``,
        ``cycle``, ``samples``, ``coverage``, ``safe_torque_samples``. A cycle during which the run
        diverged has its metrics set to None, as the offline runner does.
    traces : dict
        TraceKey(condition, controller, mode) -> the :class:`~exo_study.experiment.Trace` of the
        first cycle (for the figures; the offline runner's type).
    """
    s = _run_settings(run)
    problems = run.problems
    lab = _labels(s, run)
    if run.state is None or run.desired is None or run.desired.count == 0 or run.state.count == 0:
        problems.append("no matching streams: nothing to analyse")
        return [], {}
    streams = _streams(run, problems)
    rate, st = lab.control_rate_hz, streams.st
    period_ns = 1e9 / rate if math.isfinite(rate) and rate > 0 else (
        float(np.median(np.diff(st))) if len(st) > 1 else 1e6)
    lag_ns = _effort_lag_ns(s, period_ns, effort_lag_s, problems)
    gap_ns = int(round((max_gap_s * 1e9) if max_gap_s is not None else 2.5 * period_ns))
    grid = _on_grid(run, streams, lag_ns, gap_ns, problems)
    events = _run_events(run, problems)
    cycles = _cycles(run, streams.t_grid, grid.step_ns, problems)
    T, diverged_at = cycles.period_s, events.diverged_at
    reading = _reading(s, run, problems)
    rows, traces = [], {}
    err_all = model_rate_to_clinical_deg(streams.q_d - grid.q_at)
    empty = []
    for c in range(cycles.count):
        sel = np.flatnonzero((cycles.cycle_of == c) & grid.ok)
        if sel.size == 0:
            empty.append(c)
            continue
        t_c = cycles.rel_s[sel] - c * T
        ff, fb = _parts_at(run.parts, streams.t_grid[sel], c, problems)
        met = trial_metrics(err_all[sel][None], grid.tau_at[sel][None], t_c, T,
                            tau_feedback=fb, tau_feedforward=ff)
        diverged = diverged_at is not None and diverged_at < (c + 1) * T
        coverage = sel.size / cycles.expected(c)
        if coverage < 1 and not diverged:
            problems.append(f"cycle {c}: {sel.size} of {cycles.expected(c)} samples ({coverage:.0%}); metrics "
                            f"over what is there")
        n_safe, commanded = _commanded_metrics(c, grid.safe_at[sel], err_all[sel], grid.tau_at[sel],
                                               t_c, T, diverged, problems)
        law = _law_of_cycle(c, T, lab.controller, events.law_changes, run.epoch_ns)
        rows.append(CycleRow(
            condition=lab.condition, subject=lab.subject, trajectory=s.get("trajectory"),
            speed_m_s=lab.speed_m_s, period_s=T, controller=law, mode=lab.mode_label,
            hold="sampled" if lab.mode == "lockstep" else lab.mode, control_rate_hz=rate, trial=c,
            seed=s.get("seed"), diverged=bool(diverged),
            diverged_at_s=diverged_at if diverged else None,
            # as the offline runner: a diverged cycle has no metrics
            metrics=None if diverged else met.row(0),
            bag=str(run.path), cycle=c, samples=int(sel.size), coverage=coverage,
            safe_torque_samples=n_safe, metrics_commanded=commanded, reading=reading))
        if c == 0:
            traces[TraceKey(lab.condition, law, lab.mode_label)] = Trace(
                t=t_c, q_deg=model_to_clinical_deg(grid.q_at[sel]),
                q_d_deg=model_to_clinical_deg(streams.q_d[sel]), tau=grid.tau_at[sel],
                error_deg=err_all[sel], diverged=bool(diverged))
    if empty:
        problems.append(f"{len(empty)} cycle(s) without samples: {empty[:5]}{' ...' if len(empty) > 5 else ''}")
    return rows, traces


def analyze_bags(paths, topics: Topics = Topics(), **options):
    """Analyse several bags: (rows, traces, problems per bag)."""
    rows, traces, problems = [], {}, {}
    for p in paths:
        try:
            run = load_bag(p, topics)
            r, tr = analyze_run(run, **options)
        except Exception as exc:  # noqa: BLE001 - a damaged bag is reported, never a traceback
            problems[str(p)] = [f"analysis failed: {type(exc).__name__}: {exc}"]
            continue
        for key in tr.keys() & traces.keys():
            run.problems.append(f"another bag has the same condition, law and mode {key}: figures show "
                                f"this one; improvements pair cycles by index across such bags")
        rows += r
        traces.update(tr)
        problems[str(p)] = run.problems
    from exo_study.experiment import paired_improvements

    return paired_improvements(rows), traces, problems
