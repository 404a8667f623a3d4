"""Whether the person tracker's confidence means something: its fixes against the truth.

A tracker that says "within 10 cm" must be within 10 cm about as often as it claims.  Each
fix of :class:`~host.perception.person_tracker.PersonTracker` carries a position covariance;
its 95 % ellipse is where the squared Mahalanobis distance is at most
:data:`CHI2_95_2DOF` (the chi-squared 0.95 quantile, two degrees of freedom: −2 ln 0.05).
The emulated world knows where the person's pelvis was at every instant, so a run can
count the fixes whose truth lies inside: about 95 % for a calibrated filter, far fewer for
an overconfident one (DESIGN §4.5's ``tracking``).
"""

from __future__ import annotations

import math
from typing import Callable, Iterable

import numpy as np

#: chi-squared quantile 0.95 with 2 degrees of freedom (= -2 ln 0.05)
CHI2_95_2DOF = -2.0 * math.log(0.05)


def track_calibration(tracked: Iterable, truth_at: Callable[[float], tuple[float, float]]) -> dict:
    """``{"fixes", "inside_95", "fraction_inside_95", "error_m": {"median", "p95"},
    "by_range": {source: {"fixes", "inside_95"}}}`` of the tracker's fixes
    (:class:`~host.perception.person_tracker.TrackedFix`, map frame) against
    ``truth_at(t)``, the person's true map position at ``t``."""
    fixes = list(tracked)
    if not fixes:
        return {
            "fixes": 0,
            "inside_95": 0,
            "fraction_inside_95": None,
            "error_m": {"median": None, "p95": None},
            "by_range": {},
        }
    truth = np.array([truth_at(f.t) for f in fixes], dtype=float)
    d = truth - np.array([(f.x, f.y) for f in fixes], dtype=float)
    xx = np.array([f.cov_xx for f in fixes])
    xy = np.array([f.cov_xy for f in fixes])
    yy = np.array([f.cov_yy for f in fixes])
    det = np.maximum(xx * yy - xy * xy, 1e-12)
    mahalanobis2 = (yy * d[:, 0] ** 2 - 2.0 * xy * d[:, 0] * d[:, 1] + xx * d[:, 1] ** 2) / det
    inside = mahalanobis2 <= CHI2_95_2DOF
    errors = np.hypot(d[:, 0], d[:, 1])
    by_range = {}
    for source in sorted({f.ranged_by for f in fixes}):
        mask = np.array([f.ranged_by == source for f in fixes])
        by_range[source] = {"fixes": int(mask.sum()), "inside_95": int(inside[mask].sum())}
    return {
        "fixes": len(fixes),
        "inside_95": int(inside.sum()),
        "fraction_inside_95": round(float(inside.mean()), 4),
        "error_m": {
            "median": round(float(np.median(errors)), 3),
            "p95": round(float(np.percentile(errors, 95)), 3),
        },
        "by_range": by_range,
    }


def merge_calibration(parts: Iterable[dict]) -> dict:
    """Several runs' :func:`track_calibration` documents summed: ``{"fixes", "inside_95",
    "fraction_inside_95", "by_range"}`` (errors' quantiles do not add up, so none)."""
    fixes = inside = 0
    by_range: dict[str, dict[str, int]] = {}
    for part in parts:
        fixes += part["fixes"]
        inside += part["inside_95"]
        for source, counts in part["by_range"].items():
            total = by_range.setdefault(source, {"fixes": 0, "inside_95": 0})
            total["fixes"] += counts["fixes"]
            total["inside_95"] += counts["inside_95"]
    return {
        "fixes": fixes,
        "inside_95": inside,
        "fraction_inside_95": round(inside / fixes, 4) if fixes else None,
        "by_range": by_range,
    }
