"""The time step chosen by accuracy: the largest step whose answer matches a converged one.

A fixed default step is either wasteful (most strings and laws would allow a larger one) or
unsafe (a stiffer string may need a smaller one). :func:`choose_step` measures it instead, for
the string, law, parameter values and top speeds at hand:

1. **Bound.** The step may not exceed the output interval (rows would fall between steps), the
   sampling interval of the input records (eta, a measured top speed: a longer step would skip
   their samples, and eta's spectrum above their Nyquist frequency is not represented anyway)
   or the scheme's step limit on this string (:meth:`Scheme.step_limit`).
2. **Reference.** The same scheme at ``bound / 2**reference_halvings`` (0.625 ms for a 20-ms
   bound), checked to be converged itself: halving its step once more must move gamma and the
   period by less than a tenth of the tolerance.
3. **Trials.** Steps ``bound, bound / 2, bound / 4, ...``, largest first; the first whose gamma
   (Eq. 16, relative to ``max(gamma_ref, GAMMA_FLOOR)``) and stick-slip period are within
   ``tolerance`` (0.05 %) of the reference at every checked speed is the answer.

The check runs the deterministic law (eta = 0) over ``duration`` seconds at each speed. With eta
the response near the low end of the paper's range is irregular: a realization's gamma there
moves by 10-20 % for any change of step, even between 2.5 and 1.25 ms, so no step converges
realization by realization and the stochastic answer is a distribution. Case STUDY of
``drillid bench`` checks that distribution: on the paper's full study the 20-ms step changes no
speed's P(gamma > 0.5) and moves the mean gamma by at most 0.09 % (at 10 rad/s), inside the
500-sample study's 95 % Monte Carlo interval. The check is cached by structure: a JSON file
under the kernel cache, keyed by the string's structure key, the law's structure and values,
the scheme, the speeds, the intervals and the tolerance, so it costs a few seconds once and
nothing afterwards.

>>> from drillid.model.params_io import ModelParameters
>>> from drillid.model.string import StringDescription
>>> from drillid.resources import FIELD_STRING, resource_path
>>> model = ModelParameters.paper()
>>> string = StringDescription.from_toml(resource_path(FIELD_STRING))
>>> choice = choose_step(string, model.law, model.values, [6.0, 27.0])  # doctest: +SKIP
>>> choice.dt_s                                                         # doctest: +SKIP
0.02
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from drillid.errors import ConfigError, SimulationError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.serialize import write_json
from drillid.simulate.schemes import DEFAULT_SCHEME, get_scheme
from drillid.toolchain import kernel_cache_dir

__all__ = [
    "AUTO",
    "DEFAULT_TOLERANCE",
    "GAMMA_FLOOR",
    "StepChoice",
    "StepTrial",
    "check_speeds",
    "choose_step",
    "resolve_step",
]

logger = logging.getLogger(__name__)

#: The value of ``dt`` (and ``--dt``) that asks for the step chosen by accuracy.
AUTO = "auto"
#: Largest relative change of gamma and of the period against the converged reference.
DEFAULT_TOLERANCE = 5e-4
#: Gamma below this is compared in absolute terms (a relative error of a vanishing oscillation
#: says nothing about the accuracy of the stability answer, whose threshold is 0.5).
GAMMA_FLOOR = 0.1
#: Simulated time of each check run [s]: the second half is the steady-state window, several
#: stick-slip periods of the paper's string (9 s) and of slower ones.
DEFAULT_CHECK_DURATION = 600.0
#: The reference step is the bound divided by 2**REFERENCE_HALVINGS.
REFERENCE_HALVINGS = 5
#: Trial steps: bound / 2**k for k = 0 .. TRIAL_HALVINGS.
TRIAL_HALVINGS = 4
#: Bumped when the check or the integrator changes in a way that could change its answer.
CHECK_VERSION = 1


@dataclass(frozen=True)
class StepTrial:
    """One checked (speed, step): the response and its error against the reference.

    A step whose run failed (blew up, or its torque equation did not converge) has gamma NaN,
    no period, an infinite gamma error and ``ok`` False.
    """

    omega: float
    dt_s: float
    gamma: float
    period_s: float | None
    gamma_error: float
    period_error: float | None
    ok: bool


@dataclass(frozen=True)
class StepChoice:
    """The step chosen by :func:`choose_step`, with the evidence.

    Attributes
    ----------
    dt_s
        The chosen step [s].
    converged
        False when no trial step met the tolerance (``dt_s`` is then the scheme's default).
    bound_s, bound_reason
        The largest step allowed and what sets it.
    reference_dt_s
        The reference's step; ``reference_self_error`` the change of gamma and period when it
        is halved once more (its own convergence).
    trials
        Every checked (speed, step), references included (``dt_s == reference_dt_s``).
    cached
        Whether this answer was read from the cache.
    """

    dt_s: float
    converged: bool
    tolerance: float
    bound_s: float
    bound_reason: str
    reference_dt_s: float
    reference_self_error: float
    omegas: tuple[float, ...]
    duration_s: float
    scheme: str
    trials: tuple[StepTrial, ...] = field(default_factory=tuple)
    cached: bool = False

    def to_dict(self) -> dict[str, Any]:
        result = asdict(self)
        result["trials"] = [asdict(trial) for trial in self.trials]
        result["omegas"] = list(self.omegas)
        return result

    @classmethod
    def from_dict(cls, document: Mapping[str, Any], cached: bool = False) -> StepChoice:
        values = dict(document)
        values["trials"] = tuple(StepTrial(**trial) for trial in values.get("trials", ()))
        values["omegas"] = tuple(values["omegas"])
        values["cached"] = cached
        return cls(**values)

    def describe(self) -> str:
        """One line for logs and command output."""
        # A trial whose run failed has no error (inf, or null read back from the cache).
        worst = max((math.inf if t.gamma_error is None else abs(t.gamma_error)
                     for t in self.trials if t.dt_s == self.dt_s), default=float("nan"))
        state = "within" if self.converged else "NOT within"
        return (f"dt = {self.dt_s * 1e3:g} ms chosen by accuracy ({state} "
                f"{100 * self.tolerance:g} % of the dt = {self.reference_dt_s * 1e3:.3g} ms "
                f"reference at {', '.join(f'{w:g}' for w in self.omegas)} rad/s; gamma off by "
                f"{100 * worst:.3g} % at most; bound {self.bound_s * 1e3:g} ms, "
                f"{self.bound_reason}{'; cached' if self.cached else ''})")


def check_speeds(omegas: Sequence[float]) -> list[float]:
    """The speeds a sweep over ``omegas`` is checked at: its ends and its middle."""
    speeds = sorted({float(w) for w in omegas})
    if not speeds:
        raise ConfigError("no top speed to check the time step at")
    if len(speeds) <= 3:
        return speeds
    return [speeds[0], speeds[len(speeds) // 2], speeds[-1]]


def _bound(string: StringDescription, scheme: str, output_dt: float,
           input_dt: float | None) -> tuple[float, str]:
    limit = get_scheme(scheme).step_limit(string.reduced)
    candidates = [(float(output_dt), "the output interval")]
    if input_dt is not None:
        candidates.append((float(input_dt), "the sampling interval of the input records (eta)"))
    candidates.append((limit.dt_s, f"the {scheme} scheme's step limit ({limit.rule})"))
    return min(candidates, key=lambda item: item[0])


def _cache_path(payload: Mapping[str, Any]) -> Path:
    digest = hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]
    return kernel_cache_dir().parent / "steps" / f"{digest}.json"


def _errors(gamma: float, period: float | None, gamma_ref: float,
            period_ref: float | None) -> tuple[float, float | None]:
    gamma_error = (gamma - gamma_ref) / max(abs(gamma_ref), GAMMA_FLOOR)
    if period_ref is None and period is None:
        return gamma_error, None
    if period_ref is None or period is None:
        # One found a period and the other did not: the regimes differ.
        return gamma_error, math.inf
    return gamma_error, period / period_ref - 1.0


def choose_step(
    string: StringDescription,
    law: BitRockLaw,
    values: Mapping[str, float],
    omegas: Sequence[float],
    *,
    scheme: str = DEFAULT_SCHEME,
    output_dt: float = 0.02,
    input_dt: float | None = 0.02,
    tolerance: float = DEFAULT_TOLERANCE,
    duration: float = DEFAULT_CHECK_DURATION,
    channels: Mapping[str, float] | None = None,
    use_cache: bool = True,
) -> StepChoice:
    """The largest step within ``tolerance`` of a converged reference (see the module text).

    Parameters
    ----------
    string, law, values
        The model checked (the deterministic law: eta = 0).
    omegas
        Top speeds [rad/s] to check at; the step must pass at every one.
    scheme, output_dt
        Integrator settings of the runs the step is for.
    input_dt
        Sampling interval of the input records the runs will get (eta, measured top speed);
        None when they have none.
    tolerance
        Largest relative error of gamma and of the period.
    duration
        Simulated time of each check run [s].
    channels
        Constant values of the law's input channels, if it has any.
    use_cache
        Read and write the cached answer.

    Raises
    ------
    ConfigError
        For a non-positive tolerance, duration or empty speed list.

    When the reference is not converged itself (halving its step once more moves gamma or the
    period by more than a tenth of the tolerance: an irregular response) or no trial step meets
    the tolerance, the answer is the scheme's default step, ``converged`` is False and a warning
    is logged.
    """
    # Imported here: the runner is the heavy part, and this module is also imported for AUTO.
    from drillid.simulate.runner import Simulator

    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ConfigError(f"the step tolerance must be a positive fraction, got {tolerance}")
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"the check duration must be positive, got {duration} s")
    speeds = sorted({float(w) for w in omegas})
    if not speeds:
        raise ConfigError("no top speed to check the time step at")
    resolved = law.parameters.resolve(dict(values))
    bound, reason = _bound(string, scheme, output_dt, input_dt)
    payload = {
        "version": CHECK_VERSION, "string": string.structure_key(),
        "law": law.structure_key(), "values": {k: float(v) for k, v in sorted(resolved.items())},
        "channels": {k: float(v) for k, v in sorted((channels or {}).items())},
        "scheme": scheme, "omegas": speeds, "output_dt": float(output_dt),
        "input_dt": None if input_dt is None else float(input_dt),
        "tolerance": float(tolerance), "duration": float(duration),
    }
    path = _cache_path(payload)
    if use_cache and path.exists():
        try:
            return StepChoice.from_dict(json.loads(path.read_text())["choice"], cached=True)
        except (ValueError, KeyError, TypeError) as error:
            logger.warning("ignoring the unreadable step cache %s (%s)", path, error)

    def response(dt: float, omega: float) -> tuple[float, float | None]:
        simulator = Simulator(string, law, scheme=scheme, dt=dt, output_dt=output_dt)
        metrics = simulator.run(omega, duration, resolved, channels=channels).metrics()
        return float(metrics.gamma), metrics.period_s

    reference_dt = bound / 2 ** REFERENCE_HALVINGS
    trials: list[StepTrial] = []
    references: dict[float, tuple[float, float | None]] = {}
    self_error = 0.0
    for omega in speeds:
        gamma_ref, period_ref = response(reference_dt, omega)
        references[omega] = (gamma_ref, period_ref)
        gamma_fine, period_fine = response(reference_dt / 2, omega)
        g_error, p_error = _errors(gamma_ref, period_ref, gamma_fine, period_fine)
        self_error = max(self_error, abs(g_error), abs(p_error or 0.0))
        trials.append(StepTrial(omega, reference_dt, gamma_ref, period_ref, 0.0,
                                None if period_ref is None else 0.0, True))
    chosen: float | None = None
    if self_error <= 0.1 * tolerance:
        for k in range(TRIAL_HALVINGS + 1):
            dt = bound / 2 ** k
            passed = True
            for omega in speeds:
                try:
                    gamma, period = response(dt, omega)
                except SimulationError as error:
                    # A step too coarse for the law can fail outright (the run blows up, or
                    # its implicit torque equation stops converging): the step fails the
                    # check and a finer one is tried. Only the reference must run.
                    logger.info("step check: dt = %g ms failed at %g rad/s (%s)", dt * 1e3,
                                omega, error)
                    trials.append(StepTrial(omega, dt, math.nan, None, math.inf, None, False))
                    passed = False
                    break
                g_error, p_error = _errors(gamma, period, *references[omega])
                ok = abs(g_error) <= tolerance and (p_error is None
                                                    or abs(p_error) <= tolerance)
                trials.append(StepTrial(omega, dt, gamma, period, g_error, p_error, ok))
                if not ok:
                    passed = False
                    break
            if passed:
                chosen = dt
                break
    converged = chosen is not None
    if chosen is None:
        # An irregular response (its gamma moves with any change of step) or a step that no
        # trial meets: the scheme's own default is the documented, conservative answer.
        chosen = min(get_scheme(scheme).default_dt, bound)
        why = (f"the reference itself moves by {100 * self_error:.3g} % when its step is halved "
               "(the response may not be periodic)" if self_error > 0.1 * tolerance else
               f"no step down to {bound / 2 ** TRIAL_HALVINGS * 1e3:.3g} ms is within "
               f"{100 * tolerance:g} % of the reference")
        logger.warning("step check at %s rad/s: %s; using the %s scheme's default dt = %g ms",
                       ", ".join(f"{w:g}" for w in speeds), why, scheme, chosen * 1e3)
    choice = StepChoice(
        dt_s=chosen, converged=converged, tolerance=float(tolerance), bound_s=bound,
        bound_reason=reason, reference_dt_s=reference_dt, reference_self_error=self_error,
        omegas=tuple(speeds), duration_s=float(duration), scheme=scheme, trials=tuple(trials),
    )
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, {"key": payload, "choice": choice.to_dict()})
    logger.info("%s", choice.describe())
    return choice


def resolve_step(
    dt: float | str | None,
    string: StringDescription,
    law: BitRockLaw,
    values: Mapping[str, float],
    omegas: Sequence[float],
    **options: Any,
) -> tuple[float | None, StepChoice | None]:
    """The step to run with: ``dt`` itself, or the accuracy-chosen one when ``dt == AUTO``.

    A scheme whose step is part of its definition (the paper's, reproduced at the paper's
    step) keeps its own default under ``AUTO``: the answer is then ``(None, None)``.
    """
    if dt is None or not isinstance(dt, str):
        return dt, None
    if dt != AUTO:
        raise ConfigError(f"the time step must be a number of seconds or {AUTO!r}, got {dt!r}")
    scheme = options.get("scheme", DEFAULT_SCHEME)
    if not get_scheme(scheme).step_by_accuracy:
        return None, None
    choice = choose_step(string, law, values, check_speeds(omegas), **options)
    return choice.dt_s, choice
