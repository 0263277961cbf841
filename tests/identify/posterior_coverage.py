"""Coverage of the posterior's 95 % bands on seeded twins (issue 25, part 2).

For each seed a twin record is made, by drillid's generator (:func:`drillid.synth.generate`) or
by the independent one (:mod:`tests.twins.generator`, which shares no code with drillid), the
record is calibrated on drillid's defaults, and the posterior is drawn. A row says whether the
truth lies inside the 2.5-97.5 % band of the draws for:

* the law torque at a few bit speeds with zero acceleration (the curve the hysteresis term
  leaves when ``a = 0``), computed here with the independent generator's formula, not
  drillid's;
* the PSD's slope ``a``.

Run ``PYTHONPATH=. python tests/identify/posterior_coverage.py drillid 0-29`` (or
``independent``) to print the rows and the coverage per quantity.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tests.twins.generator import TwinSpec, law_torque, make_record

#: Bit speeds [rad/s] of the torque bands: inside every twin's slip range.
SPEEDS = (2.0, 5.0, 10.0, 20.0)

#: Record length of the coverage twins [s].
DURATION_S = 300.0


def _torque_at_rest_acceleration(values: dict[str, float], w: float) -> float:
    return float(law_torque(np.array([w]), np.array([0.0]), values)[0])


def coverage_row(seed: int, source: str = "drillid", method: str = "laplace",
                 n_draws: int = 400, duration_s: float = DURATION_S) -> dict:
    """Calibrate one twin, draw its posterior, and say which truths the 95 % bands hold."""
    from drillid.identify.calibration import calibrate_file
    from drillid.identify.posterior import Posterior
    from drillid.model.psd import PaperPSD
    from drillid.synth import generate

    started = time.perf_counter()
    if source == "drillid":
        record = generate(duration=duration_s, seed=seed)
        frame = record.frame
        truth_law = {name: float(record.values[name]) for name in
                     ("b0", "b1", "b2", "b3", "b4", "b5", "beta1", "beta2")}
        truth_slope = PaperPSD().a
    elif source == "independent":
        frame, truth = make_record(TwinSpec(seed=seed, duration_s=duration_s))
        truth_law = dict(truth.law)
        truth_slope = float(truth.psd["a"])
    else:
        raise ValueError(f"unknown source {source!r}")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "twin.csv"
        frame.to_csv(path, index=False)
        result = calibrate_file(path)
    posterior = Posterior(n_draws, method=method, seed=seed).fit(result["fit"],
                                                                 result["psd_fit"])
    draws = posterior.draws_.frame
    row: dict = {"seed": seed, "source": source, "method": posterior.method_,
                 "converged": posterior.converged_}
    for w in SPEEDS:
        torques = np.array([_torque_at_rest_acceleration(
            {k: float(v) for k, v in draw.items()}, w) for _, draw in draws.iterrows()])
        low, high = np.quantile(torques, [0.025, 0.975])
        true = _torque_at_rest_acceleration(truth_law, w)
        row[f"T{w:g}"] = bool(low <= true <= high)
        row[f"T{w:g}_band"] = (float(low), float(high), true)
    low, high = np.quantile(draws["a"], [0.025, 0.975])
    row["slope"] = bool(low <= truth_slope <= high)
    row["slope_band"] = (float(low), float(high), truth_slope)
    row["seconds"] = time.perf_counter() - started
    return row


QUANTITIES = (*(f"T{w:g}" for w in SPEEDS), "slope")


def coverage(rows: list[dict]) -> dict[str, float]:
    """Share of rows whose band holds the truth, per quantity and pooled."""
    shares = {q: float(np.mean([row[q] for row in rows])) for q in QUANTITIES}
    shares["pooled"] = float(np.mean([row[q] for row in rows for q in QUANTITIES]))
    return shares


def _seeds(text: str) -> list[int]:
    if "-" in text:
        first, last = (int(v) for v in text.split("-"))
        return list(range(first, last + 1))
    return [int(v) for v in text.split(",")]


if __name__ == "__main__":
    source = sys.argv[1] if len(sys.argv) > 1 else "drillid"
    seeds = _seeds(sys.argv[2]) if len(sys.argv) > 2 else list(range(5))
    method = sys.argv[3] if len(sys.argv) > 3 else "laplace"
    rows = []
    for seed in seeds:
        row = coverage_row(seed, source, method)
        rows.append(row)
        print(seed, {q: row[q] for q in QUANTITIES}, {q: row[f"{q}_band"] for q in QUANTITIES},
              f"{row['seconds']:.0f} s", flush=True)
    print("coverage", coverage(rows), flush=True)
