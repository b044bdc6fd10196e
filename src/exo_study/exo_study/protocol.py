"""The simulation protocol as typed values: initial offsets, metric definitions, effort timing.

One place for what the paper's protocol (section 3.2.1; spec section 6) leaves to be chosen,
shared by the offline runner (:mod:`.experiment`), the plant (:mod:`.plant`, and through it the
plant node) and the bag analysis (``exo_analysis``):

- :func:`initial_offsets_deg` -- the seeding rule of the initial offsets: trial i of condition c
  with seed s is row i of ``default_rng([s, c]).uniform(-5, 5, (trials, 6))`` (clinical degrees,
  joint order l_hip .. r_ankle). The plant node's offsets are trial 0 of condition 0.
- :class:`MetricWindow` and :class:`MetricSpec` -- over which samples RMSE, max error, SSE and
  torque RMS are computed. Default: every sample of [0, T) (the protocol as written);
  ``MetricWindow.parse("0.3")`` (seconds) or ``"10%"`` (of the cycle) skips the transient.
- :class:`EffortConvention` -- how a recorded JointState ``effort`` relates to its stamp, stored
  in bags by its stable string value.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from exo_sim.conventions import (LEGACY_HELD_SENTENCE, OFFSET_RANGE_DEG, EffortConvention,  # noqa: F401
                                  initial_offsets_deg)

from exo_dynamics.errors import ParameterError
# Accepted gait-cycle durations: defined, and checked, with the gait references
from exo_gait_player.reference import PERIOD_RANGE_S  # noqa: F401 - part of this module's API
from exo_gait_player.reference import check_period as _check_gait_period

#: Fraction of the cycle, at its end, over which the steady-state error is averaged.
SSE_FRACTION = 0.10


def check_period(period_s, name: str = "period") -> float:
    """A gait-cycle duration in :data:`PERIOD_RANGE_S`, s: the gait package's one check
    (:func:`exo_gait_player.reference.check_period`), with ``name`` naming the input."""
    return _check_gait_period(period_s, name)


class WindowUnit(enum.Enum):
    """How a metric window's start is given."""

    SECONDS = "s"
    PERCENT = "%"


@dataclass(frozen=True)
class MetricWindow:
    """Where the metrics start: ``value`` seconds, or ``value`` percent of the cycle.

    The window is [start, T) of each cycle; the steady-state error keeps its own final 10 %
    (it starts at max(start, 0.9 T)). ``MetricWindow()`` (0 s) is the protocol as written: every
    sample from t = 0, the initial offset included.
    """

    value: float = 0.0
    unit: WindowUnit = WindowUnit.SECONDS

    def __post_init__(self) -> None:
        if not isinstance(self.unit, WindowUnit):
            raise ParameterError(f"metrics_from: unit: expected a WindowUnit, got {self.unit!r}")
        v = self.value
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            raise ParameterError(f"metrics_from: expected a finite start >= 0, got {v!r}")
        if self.unit is WindowUnit.PERCENT and v >= 100 * (1 - SSE_FRACTION):
            raise ParameterError(f"metrics_from: expected a start below {100 * (1 - SSE_FRACTION):g} % "
                                 f"of the cycle (the steady-state window), got {v:g} %")
        object.__setattr__(self, "value", float(v))

    @classmethod
    def parse(cls, text, field: str = "--metrics-from") -> "MetricWindow":
        """``"0.3"`` (seconds) or ``"10%"`` (of the cycle); ``expected X, got Y`` otherwise."""
        if isinstance(text, cls):
            return text
        s = str(text).strip()
        unit = WindowUnit.PERCENT if s.endswith("%") else WindowUnit.SECONDS
        num = s[:-1].strip() if unit is WindowUnit.PERCENT else (s[:-1].strip() if s.endswith("s") else s)
        try:
            v = float(num)
        except ValueError:
            v = None
        if v is None or not math.isfinite(v) or v < 0:
            raise ParameterError(f"{field}: expected seconds >= 0 (e.g. 0.3) or a percent of the cycle "
                                 f"(e.g. 10%), got {text!r}")
        try:
            return cls(v, unit)
        except ParameterError as exc:
            raise ParameterError(f"{field}: {str(exc).split(': ', 1)[1]}") from None

    @property
    def is_whole_cycle(self) -> bool:
        """True for a window starting at t = 0 (today's metrics exactly)."""
        return self.value == 0.0

    def start_s(self, period_s: float) -> float:
        """The window's start in seconds for a cycle of ``period_s``."""
        return self.value * period_s / 100.0 if self.unit is WindowUnit.PERCENT else self.value

    def check(self, period_s: float, where: str = "metrics_from") -> float:
        """The start in seconds, refused when it leaves no sample before the steady-state window."""
        start = self.start_s(period_s)
        if start >= (1 - SSE_FRACTION) * period_s:
            raise ParameterError(f"{where}: expected a start before the steady-state window "
                                 f"({(1 - SSE_FRACTION) * period_s:.3f} s of a {period_s:.3f} s cycle), "
                                 f"got {self.label}")
        return start

    @property
    def label(self) -> str:
        """``0 s``, ``0.3 s``, ``10 %``: how results record it."""
        return f"{self.value:g} %" if self.unit is WindowUnit.PERCENT else f"{self.value:g} s"


@dataclass(frozen=True)
class MetricSpec:
    """What each metric is computed over (spec section 6), all per trial and per cycle [0, T).

    Attributes
    ----------
    window : MetricWindow
        RMSE, max error, torque RMS (total, feedback, feed-forward) over the samples with
        t >= window start; SSE over t >= max(window start, (1 - sse_fraction) T).
    sse_fraction : float
        The steady-state error's final fraction of the cycle (the protocol's 10 %).

    The definitions themselves (with e the error against the **exact** reference, clinical deg):
    per-joint RMSE = sqrt(mean_k e_jk^2), overall RMSE = mean of the six per-joint RMSEs; max
    error = max |e| over joints and samples; SSE = mean |e| over joints and the SSE samples;
    torque RMS per joint = sqrt(mean_k tau_jk^2), overall = mean of the six.
    """

    window: MetricWindow = MetricWindow()
    sse_fraction: float = SSE_FRACTION

    def __post_init__(self) -> None:
        if not isinstance(self.window, MetricWindow):
            raise ParameterError(f"metrics window: expected a MetricWindow, got {self.window!r}")
        f = self.sse_fraction
        if not isinstance(f, (int, float)) or not (0 < f < 1):
            raise ParameterError(f"sse_fraction: expected a fraction in (0, 1), got {f!r}")


#: The protocol as written: every sample of the cycle, SSE over the final 10 %.
DEFAULT_METRICS = MetricSpec()


