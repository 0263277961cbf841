"""docs/design.md, section "With the calibration's uncertainty": record -> posterior -> design.

Three cases, each calibrated on a twin record (the law and PSD fitted on drillid's defaults,
then :class:`~drillid.identify.posterior.Posterior` with the method ``auto``), then designed
twice with common random numbers: with the calibration's point values (eta only) and with the
posterior draws and eta (:class:`~drillid.design.posterior.PosteriorSampler`):

* the printed law: the shipped field record (``field_data/synthetic_field_record.toml``);
* the reconstructed set (``calibration/paper_reconstructed.toml``, full stick-slip): a twin
  made by ``drillid synth`` with its law values;
* a drive-gain design on the printed law's posterior: the top speed and the proportional gain
  of a PI top drive (robust-design, lowest speed).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

__all__ = ["posterior_cases"]

#: Posterior draws per case.
DRAWS = 200


#: Most sampler steps per walker (the page says when a chain stopped there unconverged).
MAX_STEPS = 6000


def _calibrated(record_path: Path, window: tuple[float, float] | None) -> tuple[Any, Any]:
    """The calibration's point parameters and its posterior draws."""
    from drillid.identify.calibration import calibrate_file
    from drillid.identify.posterior import Posterior

    result = calibrate_file(record_path, window=window, min_cycles=0)
    posterior = Posterior(DRAWS, method="auto", max_steps=MAX_STEPS).fit(
        result["fit"], result["psd_fit"], source=record_path.name)
    return result, posterior


def _speed_case(name: str, result: Any, posterior: Any, string: Any, executor: Any,
                duration: float, omega_range: tuple[float, float], max_samples: int,
                say: Callable[[str], None]) -> dict[str, Any]:
    from drillid.design.posterior import PosteriorSampler, risk_sources
    from drillid.design.robust_speed import RobustSpeed
    from drillid.design.sampler import CommonRandomSampler

    parameters = result["parameters"]
    speeds = (omega_range[0], 0.5 * sum(omega_range), omega_range[1])
    point = CommonRandomSampler(parameters, string, duration=duration, executor=executor,
                                step_speeds=speeds)

    def search() -> RobustSpeed:
        return RobustSpeed(omega_range=omega_range, grid_step=1.0, resolution=0.25,
                           max_samples=max_samples)

    say(f"{name}: robust speed with the point estimate")
    alone = search().fit(point)
    drawn = PosteriorSampler.like(posterior.draws_, point)
    say(f"{name}: robust speed with the posterior")
    both = search().fit(drawn)
    at = both.omega_star_ if both.omega_star_ is not None else omega_range[1]
    n = (both.p_at_omega_star_ or {}).get("samples") or max_samples
    sources = risk_sources(drawn.gammas(at, n), drawn.groups(n), both.threshold)
    return {"name": name, "point": alone, "posterior": both, "at": at, "sources": sources,
            "posterior_fit": posterior}


def _star(search: Any) -> str:
    if search.status_ == "none":
        return "none in range"
    if search.status_ == "range-start":
        return f"{search.omega_star_:g} (bottom of the range)"
    return f"{search.omega_star_:g} ({search.omega_star_low_:g}-{search.omega_star_high_:g})"


def _share(split: dict[str, Any]) -> str:
    if split["parameters"] is None:
        return "not split (no variance)"
    return f"{100 * split['parameters']:.0f} %"


def posterior_cases(executor: Any, quick: bool, say: Callable[[str], None]) -> list[str]:
    """The section's Markdown lines (runs every case)."""
    from drillid.design.design_vector import DesignVariable, DesignVectorStudy
    from drillid.design.posterior import PosteriorSampler, risk_sources
    from drillid.design.sampler import CommonRandomSampler
    from drillid.model.params_io import ModelParameters
    from drillid.model.string import StringDescription
    from drillid.resources import FIELD_RECORD, FIELD_STRING, resource_path
    from drillid.synth import generate

    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    duration = 600.0 if quick else 2000.0
    window = (0.0, 300.0) if quick else None
    max_samples = 100 if quick else 500
    cases = []
    say("posterior: calibrating the shipped field record (printed law)")
    printed, printed_posterior = _calibrated(resource_path(FIELD_RECORD), window)
    cases.append(_speed_case("printed law", printed, printed_posterior, string, executor,
                             duration, (3.0, 27.0), max_samples, say))

    reconstructed = ModelParameters.read(resource_path("paper_reconstructed.toml"))
    say("posterior: a twin of the reconstructed set, calibrated")
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        twin = Path(folder) / "reconstructed_twin.csv"
        record = generate(duration=300.0 if quick else 600.0, seed=0,
                          law_values=reconstructed.values)
        record.frame.to_csv(twin, index=False)
        result, posterior = _calibrated(twin, None)
    cases.append(_speed_case("reconstructed set", result, posterior, string, executor,
                             duration, (3.0, 27.0), max_samples, say))

    say("posterior: drive-gain design (Omega and a PI drive's kp) on the printed law")
    driven = string.with_top_drive("pi")
    variables = (DesignVariable("omega", 4.0, 20.0, 4 if quick else 5),
                 DesignVariable("kp_N_m_s_rad", 200.0, 5000.0, 3 if quick else 4))
    samples, verify = (10, 40) if quick else (30, 150)

    def study() -> DesignVectorStudy:
        return DesignVectorStudy(variables=variables, samples=samples, verify_samples=verify,
                                 objective="min-omega", gamma_max=0.6)

    point_sampler = CommonRandomSampler(printed["parameters"], driven, duration=duration,
                                        executor=executor)
    design_alone = study().fit(point_sampler)
    drawn = PosteriorSampler.like(printed_posterior.draws_, point_sampler)
    design_both = study().fit(drawn)
    design_sources = None
    if design_both.x_ is not None:
        n = design_both.samples + design_both.verify_samples
        design_sources = risk_sources(design_both.gammas(drawn, design_both.x_, n),
                                      drawn.groups(n), design_both.threshold)

    lines = [
        "## With the calibration's uncertainty",
        "",
        "A design from one record should account for what the record leaves uncertain. Each "
        "case below is calibrated on a twin record (law and PSD on drillid's defaults), its "
        f"posterior drawn ({DRAWS} draws, `drillid calibrate --posterior`), and designed twice "
        "with common random numbers: with the calibration's point values (eta only) and with "
        "a parameter draw and an eta per realization (`--posterior FILE`, five etas per draw). "
        "\"Parameters' share\" is the part of the variance of the severity indicator at the "
        "posterior's answer that the parameter draws cause (law of total variance, one-way "
        "random-effects estimate).",
        "",
        "| case | posterior (law, PSD) | converged | lowest safe speed, point estimate | "
        "with the posterior | moved | P(severe) at the answer | parameters' share "
        "(indicator / gamma) |",
        "|---|---|---|---|---|---:|---:|---|",
    ]
    for case in cases:
        point, both = case["point"], case["posterior"]
        moved = ("—" if point.omega_star_ is None or both.omega_star_ is None
                 else f"{both.omega_star_ - point.omega_star_:+.2f} rad/s")
        fitted = case["posterior_fit"]
        methods = ", ".join(fitted.method_.values())
        sources = case["sources"]
        lines.append(
            f"| {case['name']} | {methods} | {'yes' if fitted.converged_ else 'no'} | "
            f"{_star(point)} | {_star(both)} | {moved} | {sources['p_hat']:.3f} at "
            f"{case['at']:g} rad/s | {_share(sources['severe'])} / {_share(sources['gamma'])} |")
    lines += ["", "Not drawn (held at the calibration's value in every draw): "
              + "; ".join(f"{case['name']}: " + ", ".join(
                  f"{k} ({v.split(':')[0]})" for k, v in case["posterior_fit"].not_drawn_.items())
                  for case in cases) + ".", ""]
    for case in cases:
        for warning in case["posterior_fit"].warnings_:
            lines.append(f"- {case['name']}: {warning}")
    if any(case["posterior_fit"].warnings_ for case in cases):
        lines.append("")

    def design_text(result: Any) -> str:
        if result.x_ is None:
            return "no feasible design"
        omega, gain = result.x_
        check = result.verification_ or {}
        return (f"Omega {omega:.2f} rad/s, kp {gain:.0f} N m s/rad (verified: "
                f"{check.get('severe', '?')}/{check.get('samples', '?')} severe, P <= "
                f"{check.get('p_high', math.nan):.3f})")

    lines += [
        "**Drive-gain design.** `drillid robust-design --top-drive pi --vars omega,kp_N_m_s_rad "
        "--bounds kp_N_m_s_rad=200:5000 --omega 4:20` on the printed law's calibration "
        f"(bound on the mean gamma {design_both.gamma_max:g}): with the point estimate "
        f"{design_text(design_alone)}; with the posterior {design_text(design_both)}"
        + ("" if design_sources is None else
           f"; parameters' share of the indicator's variance at the answer "
           f"{_share(design_sources['severe'])}") + ".",
        "",
        "Reproduce one case:",
        "",
        "```bash",
        "drillid calibrate field_data/synthetic_field_record.toml --out fit.toml "
        "--posterior 200 --posterior-out draws.csv --string calibration/field_string.toml",
        "drillid robust-speed --params fit.toml --posterior draws.csv --omega 3:27",
        "```",
        "",
    ]
    logger.info("posterior section: %d cases", len(cases))
    return lines

