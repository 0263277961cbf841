"""``docs/design.md``: the paper's robust-speed question answered by drillid, by a command."""

from __future__ import annotations

import datetime
import time
from pathlib import Path

from drillid import __version__
from drillid.design.design_vector import DesignVectorStudy
from drillid.design.robust_speed import RobustSpeed, deterministic_threshold
from drillid.design.sampler import CommonRandomSampler
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.plots.design import design_map, risk_curve
from drillid.sweep.executors import Executor

PAPER_OMEGA_STAR = 20.5
PAPER_DETERMINISTIC = 16.0


def _search(sampler, omega_range, quick):
    return RobustSpeed(omega_range=omega_range, grid_step=1.0, resolution=0.25,
                       max_samples=100 if quick else 500).fit(sampler)


def write_design_report(path: str | Path, params: str | Path, string_path: str | Path,
                        executor: Executor, quick: bool = False, progress=None) -> Path:
    """Run the paper's case and write the Markdown page (figures beside it in figures/)."""
    say = progress or (lambda message: None)
    path = Path(path)
    figures = path.parent / "figures"
    started = time.perf_counter()
    parameters = ModelParameters.read(params)
    string = StringDescription.from_toml(string_path)
    duration = 600.0 if quick else 2000.0

    def sampler(scale=1.0):
        return CommonRandomSampler(parameters, string, duration=duration, executor=executor,
                                   psd_scale=scale)

    say("robust speed on the paper's range 6-27 rad/s")
    base = sampler()
    paper_range = _search(base, (6.0, 27.0), quick)
    deterministic = deterministic_threshold(base, list(range(3, 28)), 0.5)
    say("robust speed on 3-27 rad/s")
    extended = _search(sampler(), (3.0, 27.0), quick)  # its own counter of realizations
    result = extended.to_dict(deterministic_threshold=deterministic["falls_below_at"])
    risk_curve(result, figures / "design_risk_curve.png")
    scales = (1.0, 5.0) if quick else (1.0, 5.0, 14.0)
    robustness = []
    for scale in scales:
        say(f"robust speed with eta's std x{scale:g}")
        search = extended if scale == 1.0 else _search(sampler(scale), (3.0, 27.0), quick)
        robustness.append((scale, search))
    say("design vector: Omega and a weight-on-bit scale")
    study = DesignVectorStudy(omega_range=(3.0, 8.0), scale_range=(0.6, 1.2), gamma_max=0.4,
                              grid=(6, 4), samples=20 if quick else 40,
                              verify_samples=60 if quick else 200, objective="max-rop")
    study.fit(sampler())
    design_map(study, figures / "design_map.png")
    from drillid.reports.design_posterior import posterior_cases

    posterior_lines = posterior_cases(executor, quick, say)

    def star(search):
        if search.status_ == "none":
            return "none in range"
        if search.status_ == "range-start":
            return f"{search.omega_star_:g} (bottom of the range)"
        return (f"{search.omega_star_:g} (boundary in {search.omega_star_low_:g}-"
                f"{search.omega_star_high_:g})")

    def intervals(search):
        return ", ".join(f"{i.start:g}-{i.end:g}" for i in search.safe_intervals_) or "none"

    rises = deterministic["rises_above_at"]
    falls = deterministic["falls_below_at"]
    lines = [
        "# Robust minimum speed",
        "",
        "Written by `drillid design-report`" + (" --quick (short runs, fewer samples: "
                                                 "indicative only)" if quick else "")
        + f" on {datetime.date.today().isoformat()}, drillid {__version__}, in "
        f"{time.perf_counter() - started:.0f} s. Do not edit by hand.",
        "",
        "The question (paper, section 4.2): the lowest top-drive speed at which the chance of a "
        "severity gamma above 0.5 stays below 5 %. The paper reads about 20.5 rad/s off a full "
        "Monte Carlo grid (22 speeds x 500 samples) and gives 16 rad/s for the deterministic "
        "law. drillid answers it with `drillid robust-speed`: common random numbers across "
        "speeds, sequential sampling until one-sided 95 % Wilson bounds decide, and bisection of "
        "every boundary (see `drillid.design.robust_speed`).",
        "",
        f"Runs of {duration:g} s, steady state in the second half, the paper's printed law and "
        "PSD (calibration/paper.toml).",
        "",
        "## The paper's case",
        "",
        "| quantity | paper | drillid |",
        "|---|---|---|",
        f"| lowest safe speed in 6-27 rad/s | {PAPER_OMEGA_STAR} rad/s | {star(paper_range)} |",
        f"| safe speeds in 6-27 rad/s | above 20.5 rad/s | {intervals(paper_range)} |",
        f"| safe speeds in 3-27 rad/s | — | {intervals(extended)} |",
        f"| deterministic threshold (gamma < 0.5 above) | {PAPER_DETERMINISTIC} rad/s | "
        + (f"{falls:.2f} rad/s" if falls is not None else "none: gamma never falls below 0.5")
        + " |",
        "| deterministic gamma exceeds 0.5 above | — | "
        + (f"{rises:.2f} rad/s" if rises is not None else "—") + " |",
        f"| realizations used (3-27 rad/s) | 11 000 (22 x 500) | {extended.realizations_} "
        f"(a full grid at {extended.resolution:g} rad/s would need "
        f"{extended.grid_realizations_}) |",
        "",
        "![risk curve](figures/design_risk_curve.png)",
        "",
        "**Why the answers differ.** With the printed parameters the severity *rises* with the "
        "top speed (see the [validation report](validation.md)): the law is velocity-"
        "strengthening below about 5 rad/s, so stick-slip grows with speed, and the small "
        "fluctuation of the printed PSD (std 1.4 %) lifts gamma above 0.5 at every speed from "
        "6 rad/s up. The safe speeds are therefore the *low* ones, below the paper's range, and "
        "the question \"lowest safe speed\" has the trivial answer \"the lowest speed searched\". "
        "The tool reports this instead of presenting a boundary value as an optimum. The "
        "paper's 20.5 rad/s cannot come from the printed parameters.",
        "",
        "## How the answer moves with the size of eta",
        "",
        "The paper's text says the torque varies by \"plus or minus 20 %\", its PSD gives a "
        "standard deviation of 1.4 %: a factor of about 14.",
        "",
        "| std of eta | safe speeds in 3-27 rad/s | lowest safe speed | realizations |",
        "|---|---|---|---:|",
    ]
    for scale, search in robustness:
        lines.append(f"| x{scale:g} ({1.4 * scale:.1f} %) | {intervals(search)} | "
                     f"{star(search)} | {search.realizations_} |")
    verification = study.verification_
    lines += [
        "",
        "## Two design variables",
        "",
        "`drillid robust-design` optimises the top speed together with a weight-on-bit scale "
        "on b0 with Ipopt on surrogates fitted to simulations (logistic regression of the "
        "exceedance, quadratic mean severity), under the risk constraint and a bound on the "
        f"mean gamma ({study.gamma_max:g}). Objective here: the largest Omega x scale (a rate-"
        "of-penetration proxy), since every low speed is safe with the printed law.",
        "",
        f"Result: {study.message_}.",
        "",
        (f"Checked with {verification['samples']} fresh realizations at the optimum: "
         f"{verification['severe']} severe, upper bound of P {verification['p_high']:.3f} "
         f"(risk met: {verification['risk_met']}), mean gamma "
         f"{verification['gamma_mean']:.3f} (bound met: {verification['mean_met']}).")
        if verification else "No feasible design on the surrogate.",
        "",
        "![design map](figures/design_map.png)",
        "",
        *posterior_lines,
        "## Reproduce",
        "",
        "```bash",
        "drillid robust-speed --omega 3:27 --psd-scales 1,5,14 --json rs.json "
        "--report rs_figures",
        "drillid robust-design --objective max-rop --omega 3:8 --json design.json",
        "drillid design-report   # rewrites this page",
        "```",
        "",
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path
