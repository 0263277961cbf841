"""Posterior predictive check at the string level: do the draws reproduce the record's cycles?

A posterior fitted on the slip samples' torque can be right about the torque curve and still
wrong about the stick-slip the string makes with it (a wrong string, a missing effect). The
check simulates the string at the record's top speed with each of a set of draws and an eta
of its own, over the record's length after a start-up transient, and measures the same
statistics on every run and on the record with one function
(:func:`drillid.simulate.metrics.analyse`, after the same 0.5-s moving average and with the
record's own stick threshold): the severity gamma, the period of the oscillation, the highest
bit speed and the share of time stuck. The record's value is bracketed
when it lies inside the 2.5-97.5 % range of the simulated ones; its rank among them (0-1) says
on which side it falls otherwise.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from drillid.errors import DataError, DrillidError
from drillid.model.draws import ParameterDraws

logger = logging.getLogger(__name__)

__all__ = ["STATISTICS", "predictive_check", "record_statistics"]

#: The statistics compared, with their units. The lowest bit speed is not among them: on a
#: record it is the sensor's noise during stick, in a simulation zero.
STATISTICS = {"gamma": "1", "period_s": "s", "speed_max_rad_s": "rad/s", "stick_share": "1"}

#: Centred moving average applied to the record's and every simulation's bit speed before
#: the statistics [s]: a measured speed's noise around zero in stick otherwise counts as
#: cycles (measured on the shipped record: a "period" of 3.7 s instead of 9.0 s).
SMOOTHING_S = 0.5

#: Start-up transient simulated before the record's length [s] (the shipped string settles
#: within about 150 s from rest).
WARMUP_S = 200.0


def _statistics(time: np.ndarray, speed: np.ndarray, omega: float, start: float,
                threshold: float) -> dict[str, float]:
    from scipy.ndimage import uniform_filter1d

    from drillid.simulate.metrics import analyse

    step = float(np.median(np.diff(time)))
    window = max(1, int(round(SMOOTHING_S / step)) | 1)
    smoothed = uniform_filter1d(np.asarray(speed, dtype=float), window, mode="nearest")
    metrics = analyse(time, smoothed, omega, steady_from=start, stick_threshold=threshold)
    span = metrics.window_end_s - metrics.window_start_s
    return {"gamma": float(metrics.gamma),
            "period_s": math.nan if metrics.period_s is None else float(metrics.period_s),
            "speed_max_rad_s": float(metrics.speed_max),
            "stick_share": float(sum(metrics.stick_durations_s) / span) if span > 0
            else math.nan}


def record_statistics(frame: Any, omega: float | None = None
                      ) -> tuple[dict[str, float], float, float]:
    """The record's statistics, the top speed they are taken at and the stick threshold.

    The stick threshold is the record's own (:func:`drillid.data.preprocess.segment_phases`:
    above its speed noise); the simulations are judged with the same.

    Raises
    ------
    DataError
        Without a top speed (no ``top_speed_rad_s`` column and no ``omega``).
    """
    from drillid.data.preprocess import segment_phases

    if omega is None:
        if "top_speed_rad_s" not in frame.columns:
            raise DataError("the posterior predictive check needs the record's top speed: the "
                            "record has no top_speed_rad_s column; give --omega")
        omega = float(np.nanmedian(frame["top_speed_rad_s"].to_numpy(dtype=float)))
    time = frame["time_s"].to_numpy(dtype=float)
    speed = frame["bit_speed_rad_s"].to_numpy(dtype=float)
    keep = np.isfinite(speed)
    time, speed = time[keep], speed[keep]
    rate = 1.0 / float(np.median(np.diff(time)))
    threshold = float(segment_phases(speed, time=time, sample_rate_hz=rate).threshold_rad_s)
    return (_statistics(time, speed, float(omega), float(time[0]), threshold), float(omega),
            threshold)


def predictive_check(draws: ParameterDraws, law: Any, string: Any, frame: Any, *,
                     omega: float | None = None, n_runs: int = 40, seed: int = 0,
                     warmup_s: float = WARMUP_S) -> dict[str, Any]:
    """Simulate ``n_runs`` draws of ``law`` on ``string`` (one eta each) and compare their
    statistics with those of the record ``frame`` (canonical columns).

    Returns
    -------
    dict
        ``omega``, ``duration_s``, ``runs`` (ok), ``failed``, and per statistic ``record``,
        ``simulated`` (2.5, 50, 97.5 % quantiles), ``rank`` (share of runs below the record)
        and ``bracketed``; ``all_bracketed``.
    """
    from drillid.simulate.stochastic import StochasticSimulator

    draws.check(law)
    record, omega, threshold = record_statistics(frame, omega)
    time = frame["time_s"].to_numpy(dtype=float)
    length = float(time[-1] - time[0])
    duration = warmup_s + length
    rng = np.random.default_rng(seed)
    rows = [int(row) for row in rng.choice(draws.n, size=min(n_runs, draws.n), replace=False)]
    # One compiled simulator of the string and law serves every draw (values are run inputs).
    shared = StochasticSimulator(string, law, draws.law_values(rows[0]),
                                 draws.psd(rows[0])).simulator
    runs: list[dict[str, float]] = []
    failed = 0
    for k, row in enumerate(rows):
        drawn = StochasticSimulator(string, law, draws.law_values(row), draws.psd(row),
                                    simulator=shared)
        try:
            result = drawn.run(omega, duration, np.random.SeedSequence([seed, k]),
                               record_top=False)
        except DrillidError as error:  # a failed run (blow-up, bad eta grid) is counted
            logger.warning("predictive run %d failed: %s", k, error)
            failed += 1
            continue
        runs.append(_statistics(result.time, result.bit_speed, omega, warmup_s, threshold))
    if not runs:
        raise DataError("every posterior predictive run failed (see the log)")
    table: dict[str, Any] = {}
    for name in STATISTICS:
        simulated = np.array([run[name] for run in runs], dtype=float)
        simulated = simulated[np.isfinite(simulated)]
        value = record[name]
        if simulated.size == 0 or not math.isfinite(value):
            table[name] = {"record": value, "simulated": None, "rank": None, "bracketed": None}
            continue
        low, middle, high = np.quantile(simulated, [0.025, 0.5, 0.975])
        table[name] = {"record": value, "simulated": [float(low), float(middle), float(high)],
                       "rank": float(np.mean(simulated < value)),
                       "bracketed": bool(low <= value <= high)}
    judged = [entry["bracketed"] for entry in table.values() if entry["bracketed"] is not None]
    return {"omega": omega, "duration_s": duration, "warmup_s": warmup_s,
            "stick_threshold_rad_s": threshold, "smoothing_s": SMOOTHING_S, "runs": len(runs),
            "failed": failed, "statistics": table, "all_bracketed": bool(all(judged))}

