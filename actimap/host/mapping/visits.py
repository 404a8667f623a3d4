"""Visits: one semantic-map observation per activity the person performs at a place.

The recogniser emits a :class:`~host.messages.DailyActivity` every few hops while the
person stays put, each carrying the daily filter's posterior *so far* over that stationary
bout (its ``t_start``).  Folding every one of them into the furniture belief would count
one act of eating as twenty independent observations, so the belief would swing to
certainty on whatever the first seconds looked like.  The paper updates once per activity
performed (§5, §6.3); a :class:`VisitSegmenter` therefore groups the emissions of one bout
into a *visit* and, when the bout ends, yields a single :class:`Visit` with

- the bout's **most confident** emission (the filter accumulates evidence over the bout,
  so this is normally one of the last; but a bout can end in a different posture — a
  person sitting up on the bed edge before getting up — whose few seconds should not
  outvote a minute of lying), and
- the person's **position** over the bout: the person tracker's filtered positions at
  the bout's fixes, each weighted by the inverse of its variance (weak fixes count too,
  with their grown variance: a person lying on a bed is a wide, low blob the follower will
  not chase but whose position is still right to a few decimetres), and its uncertainty
  ``sigma_m``: the fixes' variances' harmonic mean, not their sum's inverse — successive
  filtered positions share their errors, so a hundred of them know no more than the last
  few.  Fixes without a variance fall back to the confidence-weighted mean.  With no fix
  at all in the bout (the camera never saw them) the visit is *not* placed — counted in
  ``unplaced`` — since any guess would merge unrelated activities into one place and
  corrupt its belief.

A bout ends when a new one starts (another ``t_start``), when the person has been seen
walking for ``walk_end_s``, or at :meth:`finish`.  Bouts shorter than ``min_duration_s``
(standing still for a moment on the way somewhere) are dropped.  Pure state machine over
timestamped records, like every pipeline stage.
"""

import math
from dataclasses import dataclass
from typing import Any, Optional

from actimap.host.messages import BodyActivity, DailyActivity, PersonFix


@dataclass(frozen=True)
class Visit:
    """One activity bout at one place: what the semantic map observes."""

    t: float  # when the bout ended (s)
    t_start: float
    x: float  # person position, map frame (m)
    y: float
    activity: DailyActivity  # the bout's final recogniser output (label + posterior)
    fixes: int  # how many camera fixes the position is the mean of
    sigma_m: Optional[float] = None  # the position's 1-sigma uncertainty (m), if known


class VisitSegmenter:
    """Group daily-activity emissions into visits; see the module docstring."""

    def __init__(
        self, min_duration_s: float = 8.0, walk_end_s: float = 2.0, min_confidence: float = 0.05
    ) -> None:
        self.min_duration_s = float(min_duration_s)
        self.walk_end_s = float(walk_end_s)
        self.min_confidence = float(min_confidence)
        self._open: dict[str, Any] | None = None  # {"t_start", "best", "last": DailyActivity}
        self._walking_since: float | None = None
        # recent (t, x, y, weight, sigma_m) map-frame fixes
        self._fixes: list[tuple[float, float, float, float, float | None]] = []
        self.dropped_short = 0
        self.unplaced = 0

    # ----------------------------------------------------------------- inputs

    def on_fix(self, fix: PersonFix | None, sigma_m: Optional[float] = None) -> None:
        """A tracker fix with a map position (``fix.x``/``fix.y`` set) and, from the
        person tracker, the position's 1-sigma uncertainty ``sigma_m``."""
        if fix is None or fix.x is None or fix.y is None or fix.confidence < self.min_confidence:
            return
        weight = fix.confidence if sigma_m is None else 1.0 / max(sigma_m, 1e-3) ** 2
        self._fixes.append((fix.t, fix.x, fix.y, weight, sigma_m))
        if len(self._fixes) > 4000:
            del self._fixes[:2000]

    def on_body(self, body: BodyActivity) -> list[Visit]:
        """A body-activity decision; walking long enough closes the open visit."""
        if body.label != "walking":
            self._walking_since = None
            return []
        if self._walking_since is None:
            self._walking_since = body.t
        if self._open is not None and body.t - self._walking_since >= self.walk_end_s:
            return self._close(body.t)
        return []

    def on_daily(self, daily: DailyActivity) -> list[Visit]:
        """A daily-activity emission of the recogniser."""
        out: list[Visit] = []
        if self._open is not None and abs(daily.t_start - self._open["t_start"]) > 1e-6:
            out = self._close(daily.t)
        if self._open is None:
            self._open = {"t_start": daily.t_start, "best": daily}
        self._open["last"] = daily
        if _confidence(daily) >= _confidence(self._open["best"]):
            self._open["best"] = daily
        return out

    def finish(self, t: float) -> list[Visit]:
        """End of the session: close the open visit, if any."""
        return self._close(t) if self._open is not None else []

    def status(self) -> dict[str, int]:
        """Bouts not made observations: too short, or never seen by the camera."""
        return {"dropped_short": self.dropped_short, "unplaced": self.unplaced}

    @property
    def open_activity(self) -> Optional[str]:
        """Label of the bout under way (for progress output), or None."""
        return self._open["last"].label if self._open is not None else None

    # ----------------------------------------------------------------- closing

    def _close(self, t):
        visit, self._open = self._open, None
        last = visit["last"]
        if last.t - visit["t_start"] < self.min_duration_s:
            self.dropped_short += 1
            return []
        inside = [f for f in self._fixes if visit["t_start"] <= f[0] <= last.t]
        self._fixes = [f for f in self._fixes if f[0] > last.t]
        if not inside:
            self.unplaced += 1
            return []
        weight = sum(f[3] for f in inside)
        x = sum(f[1] * f[3] for f in inside) / weight
        y = sum(f[2] * f[3] for f in inside) / weight
        sigma_m = None
        if all(f[4] is not None for f in inside):
            sigma_m = math.sqrt(len(inside) / weight)
        return [
            Visit(
                t=float(t),
                t_start=visit["t_start"],
                x=x,
                y=y,
                activity=visit["best"],
                fixes=len(inside),
                sigma_m=sigma_m,
            )
        ]


def _confidence(daily):
    """Probability of the emission's own label (1.0 for a bare label)."""
    return float(daily.posterior.get(daily.label, 1.0)) if daily.posterior else 1.0
