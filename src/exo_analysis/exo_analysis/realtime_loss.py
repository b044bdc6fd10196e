"""What a real-time run lost against the simulation it tries to be (issue #20 item 4), typed.

A real-time run on a loaded machine degrades: periods caught up late, periods on the safe torque
(no command young enough), command timeouts. The plant's ``finished`` event counts them and gives
the verdict with typed codes (:class:`exo_sim.stepping.Shortfall`); :func:`realtime_loss` reads
those (never the event's sentences) and, given the rows of a lock-step run of the same inputs (a
lock-step run is the deterministic simulation, equal to the offline runner), the tracking loss:
the run's RMSE over its cycles against the reference's. The target of issue #20 is CT RMSE within
:data:`RMSE_RATIO_TARGET` of lock-step and no command timeout.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass
from typing import Iterable, Sequence

from exo_sim.stepping import Shortfall

#: Issue #20's target for a real-time run under load: RMSE at most this times lock-step's.
RMSE_RATIO_TARGET = 1.5


@dataclass(frozen=True)
class RealtimeLoss:
    """One real-time run's degradation.

    Attributes
    ----------
    bag : str
    sustained : bool
        The plant's verdict (rate, late periods and safe-torque periods within their bounds).
    shortfalls : tuple of Shortfall
        Why not (empty when sustained).
    periods, late_periods, safe_torque_periods, command_timeouts : int
    safe_torque_share, late_share : float
        Shares of the run's periods (0..1).
    rmse_deg : float or None
        The run's RMSE, mean over its cycles, deg.
    reference_rmse_deg : float or None
        The lock-step reference's, over the same cycles (None: no reference given).
    rmse_ratio : float or None
    within_target : bool or None
        ``rmse_ratio <= RMSE_RATIO_TARGET`` and no command timeout (None without a reference).
    host_steal_share : float or None
        Share (0..1) of the machine's CPU time the hypervisor took during the run (the plant's
        ``finished`` event; None where unknown): a stalled VM, not the loop, when it is large.
    """

    bag: str
    sustained: bool
    shortfalls: tuple[Shortfall, ...]
    periods: int
    late_periods: int
    safe_torque_periods: int
    command_timeouts: int
    safe_torque_share: float
    late_share: float
    rmse_deg: float | None = None
    reference_rmse_deg: float | None = None
    rmse_ratio: float | None = None
    within_target: bool | None = None
    host_steal_share: float | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["shortfalls"] = [s.value for s in self.shortfalls]
        return d

    def line(self) -> str:
        """One line for people (what exo-analyze prints)."""
        verdict = "sustained" if self.sustained else "degraded" + (
            " (" + ", ".join(s.value for s in self.shortfalls) + ")" if self.shortfalls else "")
        out = (f"real time {verdict}: {self.safe_torque_share * 100:.1f} % of {self.periods} periods on the safe "
               f"torque, {self.late_share * 100:.1f} % caught up late, {self.command_timeouts} command timeout(s)")
        if self.rmse_ratio is not None:
            out += (f"; RMSE {self.rmse_deg:.3f} deg = {self.rmse_ratio:.2f}x the lock-step reference's "
                    f"{self.reference_rmse_deg:.3f} deg (target <= {RMSE_RATIO_TARGET:g}x, no command timeout: "
                    f"{'met' if self.within_target else 'NOT met'})")
        elif self.rmse_deg is not None:
            out += f"; RMSE {self.rmse_deg:.3f} deg (no lock-step reference given: --lockstep-reference)"
        if self.host_steal_share is not None:
            out += f"; the host took {self.host_steal_share * 100:.1f} % of the CPU time (steal)"
        return out


def _mean_rmse(rows: Iterable) -> float | None:
    vals = [r["rmse_deg"] for r in rows if r["rmse_deg"] is not None and math.isfinite(r["rmse_deg"])]
    return statistics.mean(vals) if vals else None


def realtime_loss(events: Sequence[dict], rows: Sequence, reference_rows: Sequence | None = None,
                  bag: str = "") -> RealtimeLoss | None:
    """The loss of the run whose events and cycle rows are given (None: not a real-time run, or
    no ``finished`` event: nothing to say). ``reference_rows``: the lock-step run's rows; the
    cycles compared are those both have."""
    fin = next((e for e in reversed(list(events)) if e.get("event") == "finished"), None)
    if fin is None or "sustained" not in fin:
        return None
    codes = []
    for c in fin.get("shortfalls") or ():
        try:
            codes.append(Shortfall(c))
        except ValueError:
            continue  # a code of a later version: the counts below still tell
    steps = int(fin.get("steps") or 0)
    periods = max(steps, 1)
    late = int(fin.get("missed_periods") or 0)
    safe = int(fin.get("safe_steps") or 0)
    timeouts = int(fin.get("command_timeouts") or 0)
    rmse = ref = ratio = within = None
    if reference_rows is not None:
        cycles = {r["cycle"] for r in rows} & {r["cycle"] for r in reference_rows}
        rmse = _mean_rmse(r for r in rows if r["cycle"] in cycles)
        ref = _mean_rmse(r for r in reference_rows if r["cycle"] in cycles)
        if rmse is not None and ref:
            ratio = rmse / ref
            within = ratio <= RMSE_RATIO_TARGET and timeouts == 0
    else:
        rmse = _mean_rmse(rows)
    return RealtimeLoss(bag=bag, sustained=bool(fin["sustained"]), shortfalls=tuple(codes), periods=steps,
                        late_periods=late, safe_torque_periods=safe, command_timeouts=timeouts,
                        safe_torque_share=safe / periods, late_share=min(late, steps) / periods,
                        rmse_deg=rmse, reference_rmse_deg=ref, rmse_ratio=ratio, within_target=within,
                        host_steal_share=_share(fin.get("host_steal_share")))


def _share(v) -> float | None:
    """A share in [0, 1] from an event, or None (missing, or not one)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0 else None
