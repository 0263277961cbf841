"""Fit a top drive's controller to its measured top speed and top torque.

A linear speed controller on the drive inertia obeys, at every instant,

    J w_top' = T_motor - T_top,    T_motor = kp (Omega - w_top) + ki integral(Omega - w_top) + c

(``T_top`` the torque the drive gives the string, what a top-drive torque sub reads, and ``c``
the integral's state at the start of the record), so with a measured top speed and top torque

    T_top = -J w_top' - kp e - ki E + c,    e = w_top - Omega,  E = integral(e)

is linear in ``(J, kp, ki, c)``: a bounded linear least-squares problem (J, kp, ki >= 0),
solved by ``scipy.optimize.lsq_linear`` with Newey-West standard errors (the residuals of a
stick-slip record are strongly autocorrelated). The set speed is fitted too, unless given:
``E = integral(w_top) - Omega t`` makes the model linear in ``ki Omega``, the coefficient of
``t`` (taking the mean top speed instead biases ki badly: a set speed off by 1e-3 rad/s drifts
the integral term by ki 1e-3 t, some 2 kN m over 500 s). No string model enters: the drive is
identified from its own boundary.

What it can tell apart: a ``ztorque`` drive (a PI whose controller cancels part of the inertia
by acceleration feedback) is a PI with the smaller, effective inertia here, and the fit reports
that inertia; the ``softtorque`` drive's torque feedback needs its filter and is not fitted.
The top-speed derivative is a Savitzky-Golay estimate (window ``window_s``): a wide window is
right here, the drive's dynamics are at the stick-slip frequency (0.1-0.2 Hz).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.integrate
import scipy.optimize

from drillid.data.checks import check_time
from drillid.data.preprocess import bit_acceleration
from drillid.errors import DataError, FitError
from drillid.identify.uncertainty import hac_covariance
from drillid.model.drives import TopDriveSpec

logger = logging.getLogger(__name__)

#: The columns the fit needs.
REQUIRED = ("time_s", "top_speed_rad_s", "top_torque_Nm")
#: The fitted PI parameters, in the regression's order (then the integral's initial state).
FITTED = ("inertia_kg_m2", "kp_N_m_s_rad", "ki_N_m_rad")


def require_columns(columns) -> None:
    """Refuse a record without the fit's columns, naming them and how to map them."""
    missing = [column for column in REQUIRED if column not in columns]
    if missing:
        raise DataError(
            f"the drive fit needs {', '.join(REQUIRED)}; the record has no "
            f"{', '.join(missing)}: map them with --columns (e.g. "
            "top_speed=RPM_TD:rpm,top_torque=TQ_TD:N m)")


@dataclass
class TopDriveFit:
    """Estimator of a PI top drive from a record with top speed and top torque.

    Parameters
    ----------
    set_speed
        The drive's set speed Omega [rad/s]; None: the record's mean top speed.
    window_s
        Savitzky-Golay window of the top-speed derivative [s].

    Attributes (after :meth:`fit`)
    ------------------------------
    params_, std_errors_
        ``inertia_kg_m2``, ``kp_N_m_s_rad``, ``ki_N_m_rad`` and their HAC standard errors.
    set_speed_
        The set speed used [rad/s].
    r_squared_, residual_rms_Nm_
        Share of the top torque's variance the drive model explains, and what it leaves [N m].
    at_bound_
        Parameters the fit holds at zero (the bound): the record does not support them.
    """

    set_speed: float | None = None
    window_s: float = 1.0

    def fit(self, frame: pd.DataFrame) -> TopDriveFit:
        require_columns(frame.columns)
        time = frame["time_s"].to_numpy(float)
        speed = frame["top_speed_rad_s"].to_numpy(float)
        torque = frame["top_torque_Nm"].to_numpy(float)
        for name, values in (("top_speed_rad_s", speed), ("top_torque_Nm", torque)):
            if not np.all(np.isfinite(values)):
                raise DataError(f"{name} has {int(np.sum(~np.isfinite(values)))} NaN or "
                                "infinite samples: mask or fill them before the drive fit")
        check_time(time)
        if len(time) < 50:
            raise DataError(f"{len(time)} samples are too few for the drive fit (need >= 50)")
        if np.ptp(speed) <= 1e-6 * max(1.0, float(np.mean(np.abs(speed)))):
            raise DataError("the top speed does not vary: a drive held at its set speed shows "
                            "no controller to fit (the record looks like a constant-speed top)")
        if self.set_speed is not None and not (math.isfinite(self.set_speed)
                                               and self.set_speed > 0):
            raise DataError(f"set speed {self.set_speed} must be a positive number of rad/s")
        elapsed = time - time[0]
        acceleration = bit_acceleration(time, speed, window_s=self.window_s)
        columns = [-acceleration]
        if self.set_speed is None:
            # T = -J a - kp w - ki W + (c + kp Omega) + (ki Omega) t, W = integral(w).
            integral = scipy.integrate.cumulative_trapezoid(speed, time, initial=0.0)
            columns += [-speed, -integral, np.ones_like(time), elapsed]
        else:
            error = speed - self.set_speed
            integral = scipy.integrate.cumulative_trapezoid(error, time, initial=0.0)
            columns += [-error, -integral, np.ones_like(time)]
        design = np.column_stack(columns)
        scale = np.max(np.abs(design), axis=0)
        scale[scale == 0] = 1.0
        lower = np.array([0.0, 0.0, 0.0] + [-np.inf] * (design.shape[1] - 3))
        solution = scipy.optimize.lsq_linear(design / scale, torque, bounds=(lower, np.inf))
        if not solution.success:
            raise FitError(f"the drive fit did not converge: {solution.message}")
        # The bounded solver may stop a hair outside a bound: project, never report a negative
        # gain.
        coefficients = np.maximum(solution.x / scale, lower)
        residuals = torque - design @ coefficients
        covariance = hac_covariance(design, residuals).covariance
        if self.set_speed is not None:
            omega = float(self.set_speed)
        elif coefficients[2] > 0:
            omega = float(coefficients[4] / coefficients[2])
        else:
            # No integral action: nothing fixes the set speed but the mean speed.
            omega = float(np.mean(speed))
        self.set_speed_ = omega
        self.params_ = dict(zip(FITTED, (float(v) for v in coefficients[:3]), strict=True))
        self.std_errors_ = dict(zip(FITTED, (float(math.sqrt(max(v, 0.0))) for v in
                                             np.diag(covariance)[:3]), strict=True))
        self.initial_torque_Nm_ = float(coefficients[3] - (coefficients[1] * omega
                                                            if self.set_speed is None else 0.0))
        self.at_bound_ = [name for name, value in self.params_.items() if value <= 0.0]
        self.residual_rms_Nm_ = float(np.sqrt(np.mean(residuals**2)))
        self.r_squared_ = float(1 - np.var(residuals) / np.var(torque))
        logger.info("drive fit: %s", self.describe())
        return self

    def spec(self) -> TopDriveSpec:
        """The fitted drive as a ``[top_drive]`` choice (``pi`` with the fitted values)."""
        return TopDriveSpec("pi", tuple(sorted(self.params_.items())))

    def describe(self) -> str:
        values = ", ".join(f"{name} = {self.params_[name]:.4g} +- {self.std_errors_[name]:.2g}"
                           for name in FITTED)
        held = f"; held at 0 (not supported by the record): {', '.join(self.at_bound_)}" \
            if self.at_bound_ else ""
        return (f"the drive is a PI with {values} (set speed {self.set_speed_:.4g} rad/s; "
                f"explains {100 * self.r_squared_:.1f} % of the top torque's variance, "
                f"residual {self.residual_rms_Nm_:.3g} N m){held}")

    def table(self) -> str:
        """``[top_drive]`` TOML of the fitted drive, to add to the string's file."""
        lines = ["[top_drive]", 'name = "pi"']
        lines += [f"{name} = {self.params_[name]:.6g}" for name in FITTED]
        return "\n".join(lines) + "\n"
