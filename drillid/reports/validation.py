"""The validation report ``docs/validation.md``, written by ``drillid validate``.

Every number in the report is computed here, in the run that writes it; the paper's values are
quoted with their section. Where ours differ, the report gives the reason with evidence.
"""

from __future__ import annotations

import datetime
import logging
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drillid import __version__
from drillid.model.law import BitRockLaw
from drillid.model.params_io import ModelParameters
from drillid.model.string import Section, StringDescription
from drillid.simulate.convergence import DEFAULT_CHECK_DURATION, check_speeds, choose_step
from drillid.simulate.runner import Simulator

logger = logging.getLogger(__name__)

PAPER_FREQUENCIES_HZ = (0.13, 0.42, 0.74, 1.07, 1.41)
PAPER_STICK_S = (1.34, 2.53, 2.48)
PAPER_SLIP_S = (5.4, 6.28, 6.41)
FIELD_STICK_MEAN_S, FIELD_SLIP_MEAN_S, FIELD_GAMMA = 2.82, 5.31, 0.99
FIELD_OMEGA = 12.6


@dataclass
class ValidationSettings:
    """Run lengths; ``quick`` shortens everything for the test suite."""

    duration: float = 2000.0
    omegas: tuple[float, ...] = tuple(float(w) for w in range(6, 28))
    reference_dt: float = 0.064e-3
    quick: bool = False

    @classmethod
    def make(cls, quick: bool) -> ValidationSettings:
        if quick:
            return cls(duration=300.0, omegas=(6.0, 12.0, 18.0, 27.0), reference_dt=0.128e-3,
                       quick=True)
        return cls()


def _fmt(value: float | None, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _relative(value: float, reference: float) -> str:
    return f"{100 * (value - reference) / reference:+.3f} %"


def frequencies_section(string: StringDescription) -> str:
    ours = string.reduced.all_frequencies_hz
    lines = [
        "## Natural frequencies",
        "",
        f"Field string ({Path(string.source).name}), {string.elements} linear elements "
        f"({' + '.join(str(c) for c in string.element_counts())}), clamped at the top drive "
        "(rotating frame), free at the bit. Paper: section 4.1.",
        "",
        "| mode | paper [Hz] | drillid [Hz] | difference |",
        "|---:|---:|---:|---:|",
    ]
    for k, paper in enumerate(PAPER_FREQUENCIES_HZ):
        lines.append(f"| {k + 1} | {paper:.2f} | {ours[k]:.4f} | {_relative(ours[k], paper)} |")
    # Analytic check on a uniform bar of the pipe's section: f_k = (2k - 1) / (4 L) sqrt(G/rho).
    pipe = string.sections[0]
    bar = StringDescription(sections=(Section(**{**pipe.__dict__, "elements": None}),),
                            elements=200, modes=5)
    analytic = [(2 * k - 1) / (4 * pipe.length_m) * pipe.wave_speed_m_s for k in range(1, 6)]
    numeric = bar.reduced.all_frequencies_hz[:5]
    worst = max(abs(n - a) / a for n, a in zip(numeric, analytic, strict=True))
    lines += [
        "",
        f"Mesh check: a uniform fixed-free bar of the pipe's section ({pipe.length_m:g} m, 200 "
        "elements) against f_k = (2k - 1)/(4L) sqrt(G/rho): largest difference over the first "
        f"five modes {100 * worst:.3f} %.",
        "",
    ]
    return "\n".join(lines)


def response_section(string, law, values, settings: ValidationSettings, figures: Path) -> str:
    simulator = Simulator(string, law)
    result = simulator.run(FIELD_OMEGA, settings.duration, values)
    metrics = result.metrics()
    lagged = Simulator(string, law, scheme="paper-lagged", output_dt=0.512e-3)
    lagged_duration = min(200.0, settings.duration)
    lagged_result = lagged.run(FIELD_OMEGA, lagged_duration, values)
    consistent = Simulator(string, law, scheme="paper", output_dt=0.512e-3).run(
        FIELD_OMEGA, lagged_duration, values)
    chatter_lagged = step_chatter(lagged_result.torque_on_bit)
    chatter_consistent = step_chatter(consistent.torque_on_bit)
    lagged_metrics = lagged_result.metrics()
    consistent_metrics = consistent.metrics()
    tob_1 = float(law.evaluate([1.0], [0.0], values)[0])
    tob_20 = float(law.evaluate([20.0], [0.0], values)[0])
    speeds = np.linspace(0.0, 30.0, 3001)
    curve = law.evaluate(speeds, 0.0, values)
    peak_speed = float(speeds[np.argmax(curve)])
    _plot_response(result, metrics, figures / "validation_response.png")

    def durations(values_list):
        return ", ".join(f"{v:.2f}" for v in values_list) if values_list else "none"

    sticks = metrics.regime_stick_durations_s or metrics.stick_durations_s[-3:]
    slips = metrics.regime_slip_durations_s or metrics.slip_durations_s[-3:]
    lines = [
        f"## Deterministic response at {FIELD_OMEGA} rad/s",
        "",
        f"Paper's law (calibration/paper.toml), default scheme ({simulator.scheme_name}, dt = "
        f"{simulator.dt * 1e3:g} ms), {settings.duration:g} s from rest, steady state "
        f"{metrics.window_start_s:g}-{metrics.window_end_s:g} s.",
        "",
        "| quantity | paper / field | drillid |",
        "|---|---|---|",
        f"| severity gamma | 0.99 (field, section 4.2) | {metrics.gamma:.4f} |",
        f"| periodic regime | 3-cycle (paper, Fig. 9) | {_regime_text(metrics.regime)} |",
        f"| cycle period [s] | 6.7-8.9 (paper's 3-cycle sums); 8.13 (field means) | "
        f"{_fmt(metrics.period_s)} |",
        f"| stick durations [s] | {', '.join(map(str, PAPER_STICK_S))} (paper); "
        f"{FIELD_STICK_MEAN_S} mean (field) | {durations(sticks)} |",
        f"| slip durations [s] | {', '.join(map(str, PAPER_SLIP_S))} (paper); "
        f"{FIELD_SLIP_MEAN_S} mean (field) | {durations(slips)} |",
        f"| bit speed range [rad/s] | 0 to about 26 (Fig. 2, 8) | {metrics.speed_min:.3f} to "
        f"{metrics.speed_max:.3f} |",
        f"| torque on bit at 1 rad/s [kN m] | 7 to 10.5 (field, section 3) | {tob_1 / 1e3:.2f} |",
        f"| torque on bit at 20 rad/s [kN m] | 4 to 5.8 (field, section 3) | {tob_20 / 1e3:.2f} |",
        "",
        "![steady-state response](figures/validation_response.png)",
        "",
        "**Why ours differ.** With the printed parameters the speed term "
        "b2 w^b4 / (1 + b3 w^b5) rises from zero at w = 0 to its maximum at "
        f"w = {peak_speed:.2f} rad/s and falls only slowly beyond: the law is velocity-"
        "strengthening at low speed. A decelerating bit therefore meets less torque as it slows "
        f"and turns round before it stops (lowest steady speed {metrics.speed_min:.2f} rad/s, "
        f"threshold {metrics.stick_threshold_rad_s:g} rad/s): there is no stick phase, and "
        "the oscillation settles on a single cycle. The same law, evaluated at the speeds the "
        "paper quotes, gives torques above the field ranges (table). The printed parameters "
        "therefore cannot reproduce the paper's 3-cycle regime or its stick durations; we do "
        "not tune them to hide it.",
        "",
        "**Evidence that the algebraic loop matters (and is not the cause).** The paper's "
        "Algorithm 1 does not say how the bit acceleration inside the law is obtained. "
        f"Over {lagged_duration:g} s at dt = 0.512 ms:",
        "",
        "| scheme | gamma | regime | step-to-step torque chatter [N m] |",
        "|---|---:|---|---:|",
        f"| `paper`, loop solved in every step | {consistent_metrics.gamma:.4f} | "
        f"{_regime_text(consistent_metrics.regime)} | {chatter_consistent:.2f} |",
        f"| `paper-lagged`, previous step's acceleration | {lagged_metrics.gamma:.4f} | "
        f"{_regime_text(lagged_metrics.regime)} | {chatter_lagged:.1f} |",
        "",
        "Chatter is the RMS of the torque's second difference from one step to the next; with "
        "the lagged acceleration the torque flips between the (1 + beta1) and (1 - beta1) "
        "branches every step. Neither variant produces stick phases with the printed "
        "parameters, so the lagged loop does not explain the paper's 3-cycle regime either.",
        "",
    ]
    return "\n".join(lines)


def step_chatter(torque: np.ndarray) -> float:
    """RMS of the second difference of a torque sampled every step [N m]."""
    second = np.diff(torque, 2)
    return float(np.sqrt(np.mean(second**2)))


def _regime_text(regime: int | None) -> str:
    if regime == 0:
        return "no oscillation"
    if regime is None:
        return "aperiodic"
    return f"{regime}-cycle"


def _plot_response(result, metrics, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    inside = result.time >= max(metrics.window_start_s, metrics.window_end_s - 100.0)
    figure, (top, bottom) = plt.subplots(1, 2, figsize=(11, 3.8))
    top.plot(result.time[inside], result.bit_speed[inside], lw=0.8)
    top.axhline(result.omega, color="k", ls="--", lw=0.7)
    top.set(xlabel="time [s]", ylabel="bit speed [rad/s]", title="steady state, last 100 s")
    bottom.plot(result.bit_speed[inside], result.torque_on_bit[inside] / 1e3, lw=0.8)
    bottom.set(xlabel="bit speed [rad/s]", ylabel="torque on bit [kN m]",
               title="torque against bit speed")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def gamma_section(string, law, values, settings: ValidationSettings, figures: Path) -> str:
    simulator = Simulator(string, law)
    gammas = []
    for omega in settings.omegas:
        gammas.append(simulator.run(omega, settings.duration, values).metrics().gamma)
    gammas = np.array(gammas)
    omegas = np.array(settings.omegas)
    below = omegas[gammas < 0.5]
    _plot_gamma(omegas, gammas, figures / "validation_gamma.png")
    trend = "rises" if gammas[-1] > gammas[0] else "falls"
    rows = "\n".join(f"| {w:g} | {g:.4f} |" for w, g in zip(omegas, gammas, strict=True))
    threshold = (
        "none: gamma never falls below 0.5 at or above the lowest speed where it exceeds it"
        if below.size == 0 or below.max() < omegas[gammas >= 0.5].min(initial=np.inf)
        else f"{below.min():g} rad/s"
    )
    return "\n".join([
        "## Severity against top speed (deterministic)",
        "",
        "Paper (Fig. 11, section 4.2): gamma decreases as the top speed increases and is below "
        "0.5 above 16 rad/s.",
        "",
        f"drillid, paper's law, {settings.duration:g}-s runs, second half as steady state: gamma "
        f"{trend} with the top speed, from {gammas[0]:.3f} at {omegas[0]:g} rad/s to "
        f"{gammas[-1]:.3f} at {omegas[-1]:g} rad/s. Speeds with gamma < 0.5: "
        f"{', '.join(f'{w:g}' for w in below) or 'none'}. Deterministic threshold above which "
        f"gamma < 0.5: {threshold}.",
        "",
        "| top speed [rad/s] | gamma |",
        "|---:|---:|",
        rows,
        "",
        "![gamma against top speed](figures/validation_gamma.png)",
        "",
        "**Why.** Same cause as above: the printed law is velocity-strengthening below "
        "about 5 rad/s and only weakly velocity-weakening above, so the negative damping that "
        "drives stick-slip grows with the operating speed instead of vanishing. The paper's "
        "Fig. 11 cannot come from the printed parameters.",
        "",
    ])


def _plot_gamma(omegas, gammas, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6, 4))
    axis.plot(omegas, gammas, "o-", label="drillid, paper's printed law")
    axis.axhline(0.5, color="tab:red", ls="--", label="threshold 0.5")
    axis.axvline(16, color="0.5", ls=":", label="paper's deterministic limit 16 rad/s")
    axis.set(xlabel="top speed [rad/s]", ylabel="gamma", title="severity, deterministic law")
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def step_choice_rows(string, law, values, settings: ValidationSettings) -> list[str]:
    """The step chosen by accuracy (``--dt auto``) for this string and law, with its trials."""
    speeds = check_speeds(settings.omegas)
    choice = choose_step(string, law, values, speeds,
                         duration=min(DEFAULT_CHECK_DURATION, settings.duration))
    rows = []
    for trial in choice.trials:
        role = "reference" if trial.dt_s == choice.reference_dt_s else (
            "**chosen**" if trial.dt_s == choice.dt_s else ("ok" if trial.ok else "too coarse"))
        period_error = ("—" if trial.period_error is None
                        else f"{100 * trial.period_error:+.4f} %")
        rows.append(f"| {trial.omega:g} | {trial.dt_s * 1e3:.4g} | {trial.gamma:.5f} | "
                    f"{100 * trial.gamma_error:+.4f} % | {_fmt(trial.period_s, 4)} | "
                    f"{period_error} | {role} |")
    verdict = (f"**dt = {choice.dt_s * 1e3:g} ms**" if choice.converged else
               f"no trial met the tolerance; the scheme's default dt = {choice.dt_s * 1e3:g} ms")
    return [
        "### The step chosen by accuracy (`--dt auto`, the default)",
        "",
        f"`drillid.simulate.convergence.choose_step` for this string and the printed law at "
        f"{', '.join(f'{w:g}' for w in choice.omegas)} rad/s ({choice.duration_s:g} s runs, "
        f"deterministic): the bound is {choice.bound_s * 1e3:g} ms ({choice.bound_reason}); "
        f"the reference is the same scheme at {choice.reference_dt_s * 1e3:.4g} ms, which moves "
        f"by {100 * choice.reference_self_error:.2g} % when its step is halved again; trial "
        f"steps are halved from the bound until gamma and the period are within "
        f"{100 * choice.tolerance:g} % of it at every speed: {verdict}.",
        "",
        "| top speed [rad/s] | dt [ms] | gamma | vs reference | period [s] | vs reference | |",
        "|---:|---:|---:|---:|---:|---:|---|",
        *rows,
        "",
    ]


def convergence_section(string, law, values, settings: ValidationSettings) -> str:
    duration = settings.duration
    reference = Simulator(string, law, scheme="paper", dt=settings.reference_dt).run(
        FIELD_OMEGA, duration, values).metrics()
    rows = []
    for scheme, dts in (("exponential", (0.001, 0.0025, 0.005, 0.01, 0.02)),
                        ("paper", (0.128e-3, 0.256e-3, 0.512e-3))):
        for dt in dts:
            result = Simulator(string, law, scheme=scheme, dt=dt).run(FIELD_OMEGA, duration,
                                                                      values)
            m = result.metrics()
            rows.append(f"| {scheme} | {dt * 1e3:g} | {m.gamma:.5f} | "
                        f"{_relative(m.gamma, reference.gamma)} | {_fmt(m.period_s, 4)} | "
                        f"{_relative(m.period_s, reference.period_s)} |")
    mode_rows = []
    for modes in (5, 10, 20, 40):
        m = Simulator(string.with_options(modes=modes), law).run(FIELD_OMEGA, duration,
                                                                 values).metrics()
        mode_rows.append(f"| {modes} | {m.gamma:.5f} | {_relative(m.gamma, reference.gamma)} | "
                         f"{_fmt(m.period_s, 4)} |")
    element_rows = []
    for elements in (50, 100, 200, 400):
        refined = string.with_options(elements=elements)
        m = Simulator(refined, law).run(FIELD_OMEGA, duration, values).metrics()
        f1 = refined.reduced.all_frequencies_hz[0]
        f5 = refined.reduced.all_frequencies_hz[4]
        element_rows.append(f"| {elements} | {f1:.5f} | {f5:.5f} | {m.gamma:.5f} | "
                            f"{_fmt(m.period_s, 4)} |")
    return "\n".join([
        "## Convergence",
        "",
        f"Reference: `paper` scheme at dt = {settings.reference_dt * 1e3:g} ms, 10 modes, 100 "
        f"elements: gamma = {reference.gamma:.5f}, period = {_fmt(reference.period_s, 4)} s "
        f"(top speed {FIELD_OMEGA} rad/s, {duration:g} s).",
        "",
        "### Time step",
        "",
        "Wall times are measured by `drillid bench` (see the performance page), not here.",
        "",
        "| scheme | dt [ms] | gamma | vs reference | period [s] | vs reference |",
        "|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
        *step_choice_rows(string, law, values, settings),
        "### Number of modes (default scheme)",
        "",
        "| modes | gamma | vs reference | period [s] |",
        "|---:|---:|---:|---:|",
        *mode_rows,
        "",
        "### Number of elements (default scheme, 10 modes)",
        "",
        "| elements | f1 [Hz] | f5 [Hz] | gamma | period [s] |",
        "|---:|---:|---:|---:|---:|",
        *element_rows,
        "",
    ])


def write_validation(
    path: str | Path,
    string_path: str | Path,
    params_path: str | Path,
    quick: bool = False,
    extra_sections: list[Callable[[bool, Path], str]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Run every validation case and write the Markdown report to ``path``."""
    path = Path(path)
    figures = path.parent / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    settings = ValidationSettings.make(quick)
    string = StringDescription.from_toml(string_path)
    parameters = ModelParameters.read(params_path)
    law: BitRockLaw = parameters.law
    values = parameters.values
    started = time.perf_counter()
    say = progress or (lambda message: None)
    sections = []
    say("natural frequencies")
    sections.append(frequencies_section(string))
    say("response at 12.6 rad/s")
    sections.append(response_section(string, law, values, settings, figures))
    say("gamma against top speed")
    sections.append(gamma_section(string, law, values, settings, figures))
    say("convergence in dt, modes and elements")
    sections.append(convergence_section(string, law, values, settings))
    for section in extra_sections or []:
        say(f"section {getattr(section, '__name__', section)}")
        sections.append(section(quick, figures))
    header = [
        "# Validation",
        "",
        "Written by `drillid validate`"
        + (" --quick (short runs: numbers are indicative only)" if quick else "")
        + f" on {datetime.date.today().isoformat()}, drillid {__version__}, "
        f"{platform.machine()}, in {time.perf_counter() - started:.0f} s. Do not edit by hand: "
        "run `drillid validate` again.",
        "",
        f"Inputs: string `{Path(string_path).name}`, parameters `{Path(params_path).name}`.",
        "",
    ]
    path.write_text("\n".join(header + sections))
    return path
