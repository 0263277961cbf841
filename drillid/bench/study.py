"""Case STUDY: the paper's full stochastic study, end to end, as a user runs it (issue 13).

``drillid sweep --omega 6:27:1 --samples 500 --duration 2000`` (22 speeds x 500 realizations x
2000 s, the step chosen by accuracy) in a fresh folder, on every core, as a child process: its
wall time from start to summary, and the peak resident memory of the command and its workers
(``ru_maxrss`` of the children: the largest single descendant, times the number of processes
alive at once, an upper bound).

Results unchanged: the first ``CHECK_SAMPLES`` realizations of every speed are run again at the
former fixed step, 5 ms, by the same command (``--dt 0.005``; same seeds, so the same eta), and
compared pair by pair. Where the response is regular (most speeds) gamma moves by about 1e-5;
where it is irregular (near 6 rad/s with eta, each realization's gamma is sensitive to any
perturbation: it moves by 10-20 % between 2.5 and 1.25 ms too, so no step is "converged" there
realization by realization) the answer is a distribution, and the test is statistical: per
speed, the paired change of the mean gamma and of the exceedance fraction must lie inside the
study's own 95 % Monte Carlo interval at that speed (1.96 standard errors of its 500-sample
estimate: the accuracy the study states), or be indistinguishable from zero (within two paired
standard errors: the irregular pairs scatter both ways).

``quick`` runs 3 speeds x 20 samples x 500 s: indicative only.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from drillid.bench import judge_timing
from drillid.sweep.executors import available_cores

STUDY_TARGET_S = 300.0
MEMORY_TARGET_MB = 1024.0
#: Relative change of gamma per realization accepted between the chosen and the 5-ms step.
GAMMA_CHANGE_TARGET = 5e-4
FORMER_DT = 0.005
CHECK_SAMPLES = 50
#: Half-width of a 95 % normal interval, in standard errors.
Z95 = 1.96


def _command(folder: Path, omega: str, samples: int, duration: float) -> list[str]:
    return [sys.executable, "-c", "from drillid.cli.main import cli; cli()", "sweep",
            "--omega", omega, "--samples", str(samples), "--duration", f"{duration:g}",
            "--out", str(folder), "--no-progress"]


def run(quick: bool = False) -> dict:
    """Measure case STUDY (``quick``: a small study; numbers are indicative only)."""
    omega, samples, duration = ("6:27:10.5", 20, 500.0) if quick else ("6:27:1", 500, 2000.0)
    check_samples = min(CHECK_SAMPLES, samples)
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="drillid-study-") as scratch:
        folder = Path(scratch) / "study"
        started = time.perf_counter()
        process = subprocess.run(_command(folder, omega, samples, duration),
                                 capture_output=True, text=True, check=False)
        wall = time.perf_counter() - started
        if process.returncode != 0:
            raise RuntimeError(f"the study command failed:\n{process.stderr[-2000:]}")
        # Before the check command runs, so it measures the study alone.
        memory = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        workers = available_cores()
        memory_bound = memory * (workers + 1)
        table = pd.read_parquet(folder / "results")
        document = json.loads((folder / "config.json").read_text())
        chosen_dt = float(document["identity"]["dt_s"])

        # The first realizations again at the former fixed step, the same command.
        check = Path(scratch) / "former-step"
        process = subprocess.run(
            [*_command(check, omega, check_samples, duration), "--dt", f"{FORMER_DT:g}"],
            capture_output=True, text=True, check=False)
        if process.returncode != 0:
            raise RuntimeError(f"the 5-ms check command failed:\n{process.stderr[-2000:]}")
        former = pd.read_parquet(check / "results")
    paired = table.merge(former, on=["omega_index", "sample"], suffixes=("", "_former"))
    paired = paired[(paired["status"] == "ok") & (paired["status_former"] == "ok")]
    change = (paired["gamma"] - paired["gamma_former"]).abs() / paired["gamma_former"].abs(
    ).clip(lower=0.1)
    per_speed = []
    worst_ratio = 0.0
    for omega_value, group in paired.groupby("omega"):
        study = table[(table["omega"] == omega_value) & (table["status"] == "ok")]
        n = len(study)
        mean_se = float(study["gamma"].std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
        p = float((study["gamma"] > 0.5).mean())
        # The exceedance fraction's standard error, floored at one realization in n (p = 0 or
        # 1 has none, but one flipped realization moves it by 1 / n).
        p_se = max(float(np.sqrt(p * (1 - p) / n)), 1.0 / n)
        mean_diff = group["gamma"] - group["gamma_former"]
        p_diff = ((group["gamma"] > 0.5).astype(float)
                  - (group["gamma_former"] > 0.5).astype(float))
        delta_mean, delta_p = float(mean_diff.mean()), float(p_diff.mean())
        pairs = len(group)
        paired_mean_se = float(mean_diff.std(ddof=1) / np.sqrt(pairs)) if pairs > 1 else 0.0
        paired_p_se = float(p_diff.std(ddof=1) / np.sqrt(pairs)) if pairs > 1 else 0.0
        # Unchanged: the paired change is inside the study's 95 % Monte Carlo interval, or not
        # distinguishable from zero (within two of its paired standard errors).
        ratio = max(abs(delta_mean) / max(Z95 * mean_se, 2 * paired_mean_se, 1e-12),
                    abs(delta_p) / max(Z95 * p_se, 2 * paired_p_se, 1e-12))
        worst_ratio = max(worst_ratio, ratio)
        per_speed.append({"omega": float(omega_value), "pairs": len(group),
                          "median_gamma_change": float(change[group.index].median()),
                          "largest_gamma_change": float(change[group.index].max()),
                          "delta_mean_gamma": delta_mean, "mean_gamma_se": mean_se,
                          "delta_p_exceed": delta_p, "p_exceed_se": p_se,
                          "paired_mean_se": paired_mean_se, "paired_p_se": paired_p_se,
                          "change_in_study_se": abs(delta_mean) / mean_se if mean_se > 0
                          else 0.0, "ratio_to_allowed": ratio})
    regular = float((change <= GAMMA_CHANGE_TARGET).mean()) if len(change) else float("nan")
    flips = int(((paired["gamma"] > 0.5) != (paired["gamma_former"] > 0.5)).sum())
    load_end = os.getloadavg()[0]
    realizations = len(table)
    rows = [
        judge_timing({"metric": f"full study wall, end to end ({realizations} x {duration:g} s)",
                      "value": wall, "unit": "s", "target": f"<= {STUDY_TARGET_S:g}",
                      "ok": wall <= STUDY_TARGET_S}, quick),
        {"metric": "step chosen by accuracy", "value": 1e3 * chosen_dt, "unit": "ms",
         "target": "-", "ok": None},
        {"metric": "2000-s realizations per second (2 workers)",
         "value": realizations * duration / 2000.0 / wall, "unit": "1/s", "target": "-",
         "ok": None},
        {"metric": f"peak memory, command + {workers} workers (upper bound)",
         "value": memory_bound, "unit": "MB", "target": f"<= {MEMORY_TARGET_MB:g}",
         "ok": memory_bound <= MEMORY_TARGET_MB},
        {"metric": f"pairs with gamma within {100 * GAMMA_CHANGE_TARGET:g} % of dt = "
                   f"{1e3 * FORMER_DT:g} ms ({len(paired)} pairs)", "value": 100 * regular,
         "unit": "%", "target": "-", "ok": None},
        {"metric": "pairs crossing gamma = 0.5 between the two steps", "value": flips,
         "unit": "-", "target": "-", "ok": None},
        {"metric": "largest change of mean gamma or P(gamma > 0.5) per speed, over max(study "
                   "95 % half-width, 2 paired SE)", "value": worst_ratio, "unit": "-",
         "target": "<= 1", "ok": worst_ratio <= 1.0},
        {"metric": f"load average (start, end; timings meaningful below {workers})",
         "value": f"{load_start:.1f},{load_end:.1f}", "unit": "-", "target": "-", "ok": None},
    ]
    return {"rows": rows, "quick": quick, "wall_s": wall, "realizations": realizations,
            "duration_s": duration, "dt_s": chosen_dt, "peak_memory_mb": memory_bound,
            "pairs_regular_fraction": regular, "threshold_flips": flips,
            "worst_ratio_to_allowed": worst_ratio, "per_speed": per_speed,
            "step_choice": document.get("step_choice")}

