"""A law's recorded state (the adaptive estimate theta_hat) per gait cycle, from a bag (issue #22
item 4).

The controller publishes the state on ``/exo_controller/law_state`` (sensor_msgs/JointState: names
= the parameter names, position = their values; :mod:`exo_control.law_state`). This module reads
that topic, splits it into the run's gait cycles exactly as the metrics are split
(:func:`exo_analysis.analysis.load_bag`: the ``desired_stream`` event's phase-0 time and cycle
duration), and gives per cycle the state at the cycle's first and last recorded sample; the
figure shows each parameter's trajectory relative to its starting value.

A bag without the topic (the paper's laws, earlier versions) has no estimate: :func:`load_estimate`
returns None.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_dynamics.errors import ParameterError
from exo_ros_common.topics import law_state_topic

from .analysis import Topics, load_bag

#: The default law-state topic.
LAW_STATE_TOPIC = law_state_topic()


@dataclass(frozen=True)
class EstimateRun:
    """One bag's recorded law state.

    Attributes
    ----------
    bag : str
    law : str
        ``header.frame_id`` of the messages (the law's name; ``a,b`` if several laws published).
    names : tuple of str, (K,)
    stamp_ns : ndarray (M,) int64
        The stamps of the states the values were in force at, ns.
    values : ndarray (M, K)
        The state, SI units of each parameter (kg m^2, kg m).
    epoch_ns : int
        The run's phase-0 time (its cycles' origin), ns.
    period_s : float or None
        The gait cycle's duration (None: the whole run is one cycle).
    problems : list of str
    """

    bag: str
    law: str
    names: tuple
    stamp_ns: np.ndarray
    values: np.ndarray
    epoch_ns: int
    period_s: float | None
    problems: list

    def cycle_of(self) -> np.ndarray:
        """(M,) the gait cycle of every sample (0 = the first)."""
        if self.period_s is None:
            return np.zeros(self.stamp_ns.size, dtype=int)
        rel = (self.stamp_ns - self.epoch_ns) * 1e-9
        return np.floor(rel / self.period_s + 1e-9).astype(int)

    def per_cycle(self) -> list[dict]:
        """One row per cycle and point (``start``: the cycle's first sample, ``end``: its last):
        ``bag, law, cycle, point, t_s`` (s since the cycles' origin) and one column per name."""
        rows = []
        cyc = self.cycle_of()
        for c in np.unique(cyc):
            idx = np.flatnonzero(cyc == c)
            for point, i in (("start", idx[0]), ("end", idx[-1])):
                rows.append({"bag": self.bag, "law": self.law, "cycle": int(c), "point": point,
                             "t_s": (int(self.stamp_ns[i]) - self.epoch_ns) * 1e-9,
                             **{n: float(v) for n, v in zip(self.names, self.values[i])}})
        return rows


def load_estimate(path, topics: Topics = Topics(), topic: str = LAW_STATE_TOPIC) -> EstimateRun | None:
    """The law state recorded in bag ``path`` on ``topic``, or None if it has none."""
    from exo_bag.reader import read_bag

    bag = read_bag(path, [topic])
    data = bag.topics.get(topic)
    if data is None or data.count == 0:
        return None
    run = load_bag(path, topics)   # the cycles' origin and duration, as the metrics use them
    problems = []
    values = np.asarray(data.position, dtype=float)
    ok = np.ones(data.count, dtype=bool)
    if isinstance(data.names, tuple):
        names = data.names
    else:  # the names change between messages: those named like the first are kept
        names = tuple(data.names[0])
        ok &= np.array([tuple(n) == names for n in data.names])
        problems.append(f"{topic}: {int((~ok).sum())} message(s) named unlike the first left out")
    if values.ndim != 2 or values.shape[1] != len(names):
        raise ParameterError(f"{topic}: expected {len(names)} positions per message (one per name), got an "
                             f"array of shape {values.shape}")
    finite = np.isfinite(values).all(axis=1)
    if not finite.all():
        problems.append(f"{topic}: {int((~finite).sum())} message(s) with non-finite values left out")
    ok &= finite
    frames = data.frame_id if isinstance(data.frame_id, str) else ",".join(dict.fromkeys(data.frame_id))
    order = np.argsort(data.stamp_ns[ok], kind="stable")
    return EstimateRun(str(path), frames, tuple(names), np.asarray(data.stamp_ns[ok])[order], values[ok][order],
                       int(run.epoch_ns), run.period_s, problems)


def write_cycles_csv(runs: list[EstimateRun], path: Path) -> Path:
    """Every run's :meth:`EstimateRun.per_cycle` rows into one CSV (the union of the names as columns)."""
    rows = [r for run in runs for r in run.per_cycle()]
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    return path


def figure_estimate(run: EstimateRun, path: Path) -> Path:
    """The estimate's trajectory: the mass and gravity constants (D, E) relative to their starting
    values (%), the armatures (J) in kg m^2, left leg solid and right leg dashed, cycle boundaries
    dotted."""
    from exo_study.report import _plt

    plt = _plt()

    t = (run.stamp_ns - run.epoch_ns) * 1e-9
    groups = (("D", "D (mass constants): change from the start, %"), ("E", "E (gravity moments): change from the start, %"),
              ("J", "J (armature), kg m^2"))
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for ax, (prefix, label) in zip(axes, groups):
        for k, name in enumerate(run.names):
            side, _, par = name.partition("_")
            if not par.startswith(prefix):
                continue
            v = run.values[:, k]
            y = v if prefix == "J" else (v / v[0] - 1.0) * 100.0 if v[0] != 0 else v
            ax.plot(t, y, "-" if side == "l" else "--", lw=1, label=name)
        if run.period_s:
            for c in range(1, int(np.ceil(t[-1] / run.period_s))):
                ax.axvline(c * run.period_s, color="0.7", ls=":", lw=0.8)
        ax.set_ylabel(label, fontsize=8)
        ax.legend(fontsize=6, ncol=6, loc="best")
    axes[-1].set_xlabel("time since the first cycle's start, s")
    fig.suptitle(f"{run.law} estimate: {Path(run.bag).name}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
