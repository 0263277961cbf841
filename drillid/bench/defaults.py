"""Benchmark DEFAULTS: the default law fit against a plain scipy baseline on field-like twins.

Each twin is a 600-s, 50 Hz record of the paper's law with eta at the paper's PSD, white
torque noise of 60 N m and white speed noise of 0.01, 0.03 or 0.1 rad/s, without smoothing:

* *no full stick*: the paper's field string simulated at 12.6 rad/s with the printed law
  (:func:`drillid.synth.generate`; the bit slows to about 0.5 rad/s but never sticks);
* *full stick*: prescribed stick-slip cycles with a stick phase of 1-3 s in each
  (:func:`drillid.synth.law_record`).

For each twin the default :class:`~drillid.identify.lawfit.LawFit` and the plain baseline of
:func:`drillid.bench.reference.savgol_baseline` (Savitzky-Golay speed and acceleration over 51
samples, scipy ``least_squares``) are compared by the largest relative error of their torque
curves against the true law over 1.5-25 rad/s, both branches
(:func:`drillid.bench.reference.law_curve_error`). Target: the default within 1 % on every twin.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pandas as pd

#: (stick, speed noise [rad/s]) of every twin.
TWINS = [(stick, noise) for stick in (False, True) for noise in (0.01, 0.03, 0.1)]
TORQUE_NOISE_NM = 60.0
TARGET = 0.01


def twin(stick: bool, speed_noise: float, seed: int = 1,
         duration: float = 600.0) -> tuple[pd.DataFrame, np.ndarray]:
    """One twin of the module docstring and the mask of its slip samples (for the baseline)."""
    from drillid.model.law import BitRockLaw
    from drillid.synth import law_record

    law = BitRockLaw.named("paper")
    if not stick:
        from drillid.synth import generate

        record = generate(None, duration=duration, seed=seed, smoothing_s=0.0,
                          sensor_noise={"bit_speed_rad_s": speed_noise,
                                        "torque_on_bit_Nm": TORQUE_NOISE_NM})
        frame = record.frame[["time_s", "bit_speed_rad_s", "torque_on_bit_Nm"]].copy()
        in_stick = np.zeros(len(frame), dtype=bool)
    else:
        frame = law_record(law, law.parameters.defaults(), duration=duration, seed=seed,
                           torque_noise_Nm=TORQUE_NOISE_NM, speed_noise_rad_s=speed_noise,
                           smoothing_samples=1, stick=True)
        in_stick = np.asarray(frame.attrs["stick"], dtype=bool)
    used = ~in_stick & (frame["bit_speed_rad_s"].to_numpy() > 0.3)
    return frame, used


def compare(stick: bool, speed_noise: float, seed: int = 1,
            duration: float = 600.0) -> dict[str, Any]:
    """Curve errors of the default fit and of the baseline on one twin."""
    from drillid.bench.reference import law_curve_error, savgol_baseline
    from drillid.identify.lawfit import LawFit
    from drillid.model.law import BitRockLaw

    truth = BitRockLaw.named("paper").parameters.defaults()
    frame, used = twin(stick, speed_noise, seed, duration)
    started = time.perf_counter()
    fit = LawFit().fit(frame)
    seconds = time.perf_counter() - started
    baseline = savgol_baseline(frame["time_s"].to_numpy(), frame["bit_speed_rad_s"].to_numpy(),
                               frame["torque_on_bit_Nm"].to_numpy(), used, truth)
    return {"stick": stick, "speed_noise_rad_s": speed_noise, "seed": seed,
            "default_error": law_curve_error(truth, fit.params_),
            "baseline_error": law_curve_error(truth, baseline),
            "window_s": fit.smoothing_.window_s, "fit_seconds": seconds,
            "parameters": fit.params_}


def run(quick: bool = False) -> dict[str, Any]:
    """Every twin (300 s each when quick)."""
    duration = 300.0 if quick else 600.0
    results = [compare(stick, noise, duration=duration) for stick, noise in TWINS]
    rows = []
    for result in results:
        label = (f"{'full stick' if result['stick'] else 'no full stick'}, speed noise "
                 f"{result['speed_noise_rad_s']:g} rad/s")
        rows.append({"metric": f"{label}: default fit (window {result['window_s']:g} s)",
                     "value": round(100 * result["default_error"], 3), "unit": "%",
                     "target": f"<= {100 * TARGET:g}",
                     "ok": result["default_error"] <= TARGET})
        rows.append({"metric": f"{label}: scipy Savitzky-Golay baseline",
                     "value": round(100 * result["baseline_error"], 3), "unit": "%",
                     "target": "-", "ok": None})
    return {"case": "DEFAULTS", "duration_s": duration, "twins": results, "rows": rows,
            "description": __doc__.split("\n\n", 1)[1].strip() if __doc__ else ""}
