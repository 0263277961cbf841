"""Independent references for the identification benchmarks and tests.

Nothing here uses drillid's fitting code: the law is written out in numpy, the fit is
:func:`scipy.optimize.least_squares` and the derivative is :func:`scipy.signal.savgol_filter`,
so a comparison of drillid's default fit with :func:`savgol_baseline` can fail.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

__all__ = ["BASELINE_WINDOW", "law_curve_error", "paper_torque", "savgol_baseline"]

#: Savitzky-Golay window of the plain baseline [samples] (cubic), as in the issue that set it.
BASELINE_WINDOW = 51
#: Speeds over which a fitted law is compared with the true one [rad/s].
CURVE_SPEEDS = (1.5, 25.0)
_NAMES = ("b0", "b2", "b3", "b4", "b5", "beta1", "beta2")


def paper_torque(speed: np.ndarray, acceleration: np.ndarray,
                 values: Mapping[str, float]) -> np.ndarray:
    """Torque on bit of Eq. (11)-(12), written out in numpy (positive for forward rotation)."""
    w = np.maximum(np.asarray(speed, dtype=float), 1e-12)
    a = np.asarray(acceleration, dtype=float)
    shape = values["b2"] * w ** values["b4"] / (1.0 + values["b3"] * w ** values["b5"])
    return -values["b0"] * (np.tanh(values["b1"] * w)
                            + shape * (1.0 + values.get("beta1", 0.0)
                                       * np.tanh(values.get("beta2", 0.0) * a)))


def law_curve_error(true: Mapping[str, float], fitted: Mapping[str, float],
                    speeds: tuple[float, float] = CURVE_SPEEDS, n: int = 200) -> float:
    """Largest relative difference of two laws' torque curves over ``speeds``, both branches.

    The branches are the saturated hysteresis limits (accelerating, ``a -> +inf``, and
    decelerating, ``a -> -inf``): the curves a torque-speed plot of slip shows.
    """
    w = np.linspace(*speeds, n)
    worst = 0.0
    for a in (1e6, -1e6):
        reference = paper_torque(w, np.full(n, a), true)
        other = paper_torque(w, np.full(n, a), fitted)
        worst = max(worst, float(np.max(np.abs(other - reference) / np.abs(reference))))
    return worst


def savgol_baseline(time: np.ndarray, speed: np.ndarray, torque: np.ndarray,
                    used: np.ndarray, start: Mapping[str, float],
                    window: int = BASELINE_WINDOW) -> dict[str, float]:
    """Plain fit: Savitzky-Golay speed and acceleration, then ``least_squares`` of Eq. (11)-(12).

    ``used`` selects the slip samples (the caller's mask); ``start`` gives every parameter's
    starting value (``b1`` is held there: slip samples do not determine it).
    """
    dt = float(np.median(np.diff(time)))
    smooth = savgol_filter(speed, window, 3)
    acceleration = savgol_filter(speed, window, 3, deriv=1, delta=dt)
    keep = np.asarray(used, dtype=bool) & (smooth > 0)
    w, a, measured = smooth[keep], acceleration[keep], torque[keep]
    scale = np.array([abs(start[name]) or 1.0 for name in _NAMES])

    def residual(x: np.ndarray) -> np.ndarray:
        values = {**start, **dict(zip(_NAMES, x * scale, strict=True))}
        return paper_torque(w, a, values) - measured

    lower = np.array([-np.inf, 0, 0, 1e-3, 1e-3, 0, 1e-3]) / scale
    upper = np.array([0, np.inf, np.inf, 5, 5, 1, np.inf]) / scale
    x0 = np.clip(np.ones(len(_NAMES)) * np.sign([start[n] for n in _NAMES]), lower, upper)
    x0[0] = -1.0
    solution = least_squares(residual, x0, bounds=(lower, upper), x_scale="jac")
    return {**start, **dict(zip(_NAMES, (solution.x * scale).tolist(), strict=True))}
