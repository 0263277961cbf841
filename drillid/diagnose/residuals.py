"""Where the model fails: residual maps and a written summary.

Maps (:func:`residual_maps`), each a table of the mean residual (measured minus model) per
cell, over the samples a law may be judged on (slip, away from stick):

* ``speed_branch``: bit-speed bins split by the sign of the acceleration, i.e. the forward
  (accelerating) and backward (decelerating) branches of the torque-speed loop;
* ``time``: equal time bins (trends: rock drift, bit wear);
* ``wob``: weight-on-bit quantile bins, when the record has WOB;
* ``phase``: stick and slip over *all* samples (in stick the law does not set the torque: the
  string's twist does, so a stick residual is expected and is not a failure of the law);
* ``psd``: the PSD of the relative residual ``T / T_model - 1`` next to the model's eta PSD.

A cell's ``z`` is its mean residual divided by a standard error that counts correlated samples
as one: ``n_effective = n dt / (2 tau)``, with ``tau`` the residual's correlation time.

The summary (:func:`summarize`) names the cells where the model fails most, in words a drilling
engineer reads: "below 2 rad/s while accelerating the model under-predicts torque by 12 %".
Cells are ranked by the size of the relative error among those with ``|z| >`` :data:`Z_MIN`
and at least :data:`MIN_SHARE` of the samples.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
import pandas as pd

from drillid.data.checks import fill_gaps
from drillid.diagnose.compare import LawComparison
from drillid.diagnose.crossval import correlation_time

logger = logging.getLogger(__name__)

__all__ = ["Z_MIN", "residual_maps", "summarize"]

#: A cell is reported only when its mean residual is this many standard errors from zero.
Z_MIN = 3.0
#: ... and holds at least this fraction of the judged samples.
MIN_SHARE = 0.005
#: Relative errors below this are not worth a sentence.
MIN_RELATIVE = 0.02


def _speed_edges(speed: np.ndarray) -> np.ndarray:
    top = float(np.nanpercentile(speed, 99.5))
    edges = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 12.0, 16.0, 20.0, 25.0, 30.0, 40.0, 60.0]
    edges = [e for e in edges if e < top] + [max(top, 1e-3)]
    return np.array(edges)


def _cells(frame: pd.DataFrame, key: pd.Series, label: str, tau_s: float, dt: float,
           total: int) -> pd.DataFrame:
    rows = []
    for value, group in frame.groupby(key, observed=True):
        n = len(group)
        if n == 0:
            continue
        residual = group["residual_Nm"].to_numpy()
        measured = group["torque_on_bit_Nm"].to_numpy()
        n_eff = max(1.0, n * dt / max(2.0 * tau_s, dt))
        std = float(np.std(residual)) if n > 1 else math.nan
        se = std / math.sqrt(n_eff) if n > 1 else math.nan
        mean = float(np.mean(residual))
        rows.append({label: value, "n": n, "share": n / total, "mean_residual_Nm": mean,
                     "mean_measured_Nm": float(np.mean(measured)),
                     "mean_model_Nm": float(np.mean(group["torque_model_Nm"])),
                     "relative": mean / float(np.mean(group["torque_model_Nm"]))
                     if np.mean(group["torque_model_Nm"]) else math.nan,
                     "rms_residual_Nm": float(np.sqrt(np.mean(residual**2))),
                     "z": mean / se if se and math.isfinite(se) and se > 0 else math.nan})
    return pd.DataFrame(rows)


def residual_maps(comparison: LawComparison, psd: Any | None = None,
                  n_time_bins: int = 10, n_wob_bins: int = 5) -> dict[str, Any]:
    """Residual maps of a law-level comparison (module docstring).

    Parameters
    ----------
    comparison
        From :func:`drillid.diagnose.compare.compare_law`.
    psd
        The model's eta PSD (a :class:`~drillid.model.psd.PSDModel`), drawn next to the
        residual's; None to skip it.
    """
    from drillid.identify.spectrum import welch_psd

    predictions = comparison.predictions
    used = predictions["used"].to_numpy(dtype=bool)
    judged = predictions[used]
    dt = float(np.median(np.diff(predictions["time_s"].to_numpy())))
    residual = predictions["residual_Nm"].to_numpy()
    tau = correlation_time(np.where(used, residual, np.nan), dt)
    total = len(judged)
    edges = _speed_edges(judged["bit_speed_rad_s"].to_numpy())
    speed_bin = pd.cut(judged["bit_speed_rad_s"], edges, include_lowest=True)
    branch = np.where(judged["bit_acceleration_rad_s2"].to_numpy() >= 0.0, "accelerating",
                      "decelerating")
    rows = []
    for name in ("accelerating", "decelerating"):
        part = judged[branch == name]
        cells = _cells(part, speed_bin[branch == name], "speed_bin", tau, dt, total)
        if len(cells):
            cells.insert(0, "branch", name)
            cells["speed_low"] = [interval.left for interval in cells["speed_bin"]]
            cells["speed_high"] = [interval.right for interval in cells["speed_bin"]]
            rows.append(cells)
    speed_branch = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    time = judged["time_s"]
    time_bins = pd.cut(time, np.linspace(predictions["time_s"].iloc[0],
                                         predictions["time_s"].iloc[-1], n_time_bins + 1),
                       include_lowest=True)
    time_map = _cells(judged, time_bins, "time_bin", tau, dt, total)
    maps: dict[str, Any] = {"speed_branch": speed_branch, "time": time_map,
                            "correlation_time_s": tau, "n_judged": total}
    if "wob_N" in judged.columns:
        wob_bins = pd.qcut(judged["wob_N"], n_wob_bins, duplicates="drop")
        maps["wob"] = _cells(judged, wob_bins, "wob_bin", tau, dt, total)
    phase_rows = []
    for phase, group in predictions.groupby("phase"):
        r = group["residual_Nm"].to_numpy()
        phase_rows.append({"phase": phase, "n": len(group),
                           "mean_residual_Nm": float(np.mean(r)),
                           "rms_residual_Nm": float(np.sqrt(np.mean(r**2))),
                           "judged": phase == "slip"})
    maps["phase"] = pd.DataFrame(phase_rows)
    model = predictions["torque_model_Nm"].to_numpy()
    relative = np.full(model.size, np.nan)
    good = used & (np.abs(model) > 1e-6 * np.max(np.abs(model)))
    relative[good] = predictions["torque_on_bit_Nm"].to_numpy()[good] / model[good] - 1.0
    series = fill_gaps(relative, np.isfinite(relative))
    estimate = welch_psd(series, 1.0 / dt)
    frequencies, density = estimate.frequencies, estimate.psd
    maps["psd"] = {"frequency_hz": frequencies, "residual_psd": density,
                   "model_psd": psd(np.clip(frequencies, 1e-6, None)) if psd is not None
                   else None,
                   "residual_variance": float(np.nanvar(relative[good])),
                   "model_variance": float(psd.variance()) if psd is not None else None}
    return maps


def _speed_words(low: float, high: float, top: float) -> str:
    if low <= 0.0:
        return f"below {high:g} rad/s"
    if high >= top:
        return f"above {low:g} rad/s"
    return f"between {low:g} and {high:g} rad/s"


def summarize(maps: dict[str, Any], budget: Any | None = None, top: int = 4) -> list[str]:
    """Sentences naming where the model fails most (module docstring), worst first.

    ``budget`` (a :class:`~drillid.diagnose.discovery.budget.ResidualBudget`) decides what is
    said when no cell stands out: the residual is within its noise only when the budget agrees;
    otherwise the sentence says where the excess is and what to run.
    """
    found: list[tuple[float, str]] = []
    speed_branch = maps["speed_branch"]
    if len(speed_branch):
        highest = float(speed_branch["speed_high"].max())
        for _, cell in speed_branch.iterrows():
            if not _notable(cell):
                continue
            verb = "under-predicts" if cell["mean_residual_Nm"] > 0 else "over-predicts"
            where = _speed_words(float(cell["speed_low"]), float(cell["speed_high"]), highest)
            found.append((abs(cell["relative"]),
                          f"{where} while {cell['branch']} the model {verb} torque by "
                          f"{abs(cell['relative']):.0%} ({cell['mean_residual_Nm']:+.3g} N m, "
                          f"{cell['share']:.0%} of the samples)"))
    time_map = maps["time"]
    if len(time_map) >= 3:
        centres = np.array([interval.mid for interval in time_map["time_bin"]])
        relative = time_map["relative"].to_numpy()
        slope, _ = np.polyfit(centres, relative, 1)
        change = slope * (centres[-1] - centres[0])
        strong = time_map["z"].abs().to_numpy() > Z_MIN
        if abs(change) > 2 * MIN_RELATIVE and strong.sum() >= 2:
            direction = "rises" if change > 0 else "falls"
            found.append((abs(change) / 2,
                          f"over the record the measured torque {direction} relative to the "
                          f"model by {abs(change):.0%} from start to end (a trend the model "
                          "lacks: rock strength or bit wear)"))
    wob_map = maps.get("wob")
    if wob_map is not None and len(wob_map) >= 3:
        relative = wob_map["relative"].to_numpy()
        spread = float(relative[-1] - relative[0])
        if abs(spread) > 2 * MIN_RELATIVE and (wob_map["z"].abs() > Z_MIN).sum() >= 2:
            direction = "higher" if spread > 0 else "lower"
            low, high = wob_map["wob_bin"].iloc[0], wob_map["wob_bin"].iloc[-1]
            found.append((abs(spread) / 2,
                          f"at high weight on bit ({high.left / 1e3:.0f}-{high.right / 1e3:.0f} "
                          f"kN) the measured torque is {abs(spread):.0%} {direction} relative "
                          f"to the model than at low WOB ({low.left / 1e3:.0f}-"
                          f"{low.right / 1e3:.0f} kN): the model ignores WOB"))
    found.sort(key=lambda item: -item[0])
    sentences = [text for _, text in found[:top]]
    cells = (f"no speed, branch, time or WOB cell stands out (none beyond {Z_MIN:g} "
             f"standard errors and {MIN_RELATIVE:.0%})")
    if budget is not None and budget.excess:
        # The cells average over what a residual may depend on; the budget does not.
        sentences.append(f"{cells if not sentences else 'beyond these cells'}, but "
                         f"{budget.sentence()}")
    elif budget is not None and budget.overstated:
        # The noise model cannot vouch for the residual: "within its own noise" would be a
        # conclusion drawn from it.
        sentences.append(f"{cells if not sentences else 'beyond these cells'}; but "
                         f"{budget.sentence()}")
    elif not sentences:
        sentences = [f"{cells}: the residual is within its own noise everywhere"
                     + (f" ({budget.sentence()})" if budget is not None else "")]
    psd = maps.get("psd", {})
    # With a budget, its sentence is the one account of the residual against the noise (the
    # ratio of variances below ignores the sensor noise and the record's own chance spread).
    if budget is None and psd.get("model_variance"):
        ratio = psd["residual_variance"] / psd["model_variance"]
        sentences.append(f"the relative residual has {ratio:.2g} times the variance of the "
                         "model's eta" + (" (the law misses structure that eta is not meant to "
                                          "carry)" if ratio > 2 else ""))
    return sentences


def _notable(cell: pd.Series) -> bool:
    return (cell["share"] >= MIN_SHARE and math.isfinite(cell["z"]) and abs(cell["z"]) > Z_MIN
            and math.isfinite(cell["relative"]) and abs(cell["relative"]) > MIN_RELATIVE)
