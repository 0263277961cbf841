"""The lowest top-drive speed whose risk of severe stick-slip is acceptable.

Question: the lowest Omega in a range whose **upper confidence bound** on
P(gamma > threshold) is at most ``risk``. The paper reads it off a full Monte Carlo grid (22
speeds x 500 samples). drillid answers it directly:

1. **Common random numbers.** Realization j uses the same eta at every speed
   (:class:`~drillid.design.sampler.CommonRandomSampler`), so P(Omega) estimates at nearby
   speeds differ by the response, not by sampling noise, and a boundary found by bisection does
   not wander with the draws.
2. **Sequential sampling.** At each speed visited, realizations are added in batches until the
   one-sided Wilson bounds decide: *safe* when the upper bound is <= risk, *unsafe* when the
   lower bound exceeds it, *undecided* at the sample cap (treated as not safe). Clearly unsafe
   speeds (every draw severe) are decided after the first batch; only speeds near the boundary
   need many draws.
3. **Bisection.** A coarse scan classifies the grid; every boundary between a not-safe and a safe
   grid speed is refined by bisection to ``resolution``.

Nothing assumes that P falls as Omega rises: the result is the set of safe speeds (possibly
several intervals, possibly empty), and the lowest one. When the lowest safe speed is the
bottom of the searched range, the result says so: lower speeds were not searched.

Failed realizations (integrator blow-up) count as severe (conservative) and are reported.

**Bistability.** Every run starts from the sampler's named state
(:mod:`drillid.simulate.start`, ``rest`` by default). Where a stable steady rotation and a
stick-slip cycle coexist, the realizations from one start can all miss the cycle while one
disturbance puts the bit on it. A speed whose realizations decide *safe* is therefore also run
deterministically from rest and from steady rotation with a kick; when the two end in different
regimes the speed is *bistable* and is not called safe, unless ``allow_bistable`` (``--start
steady``: the user accepts speeds that are safe only while the rotation stays steady).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.stats

from drillid.design.sampler import CommonRandomSampler
from drillid.errors import DesignError
from drillid.sweep.stats import wilson_interval

logger = logging.getLogger(__name__)

SAFE, UNSAFE, UNDECIDED, BISTABLE = "safe", "unsafe", "undecided", "bistable"


def one_sided_bounds(exceedances: int, trials: int, confidence: float) -> tuple[float, float]:
    """One-sided Wilson bounds: P >= low and P <= high, each at ``confidence``.

    Each is one end of the two-sided Wilson interval at level ``2 confidence - 1``.
    """
    if trials <= 0:
        return 0.0, 1.0
    return wilson_interval(exceedances, trials, 2.0 * confidence - 1.0)


@dataclass
class SpeedDecision:
    """What was learnt at one top speed."""

    omega: float
    samples: int
    exceedances: int
    p_hat: float
    p_low: float
    p_high: float
    state: str
    bistability: dict | None = None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class SafeInterval:
    """Speeds verified safe from ``start`` to ``end``; each end is known within a bracket
    (the neighbouring not-safe speed and the safe one), or is an end of the searched range."""

    start: float
    end: float
    start_bracket: tuple[float, float] | None
    end_bracket: tuple[float, float] | None

    def to_dict(self) -> dict:
        return {"start": self.start, "end": self.end,
                "start_bracket": list(self.start_bracket) if self.start_bracket else None,
                "end_bracket": list(self.end_bracket) if self.end_bracket else None}


@dataclass
class RobustSpeed:
    """Sequential, common-random-number search for the lowest safe top speed.

    Parameters
    ----------
    threshold
        Severity threshold on gamma (the paper: 0.5).
    risk
        Acceptable probability of gamma exceeding the threshold (the paper: 5 %).
    confidence
        One-sided confidence of the bounds on that probability.
    omega_range
        Searched speeds [rad/s], (low, high).
    grid_step
        Spacing of the coarse scan [rad/s].
    resolution
        Bisection stops when a boundary is known within this width [rad/s].
    initial_samples, batch, max_samples
        Realizations at a new speed, per added batch, and the cap per speed (the paper's 500).
    allow_bistable
        Call a bistable speed safe when its realizations are (the user asked for runs from
        steady rotation, ``--start steady``); by default a bistable speed is not safe. Needs a
        sampler with a ``bistability(omega, threshold)`` method; without one, nothing is
        checked.
    """

    threshold: float = 0.5
    risk: float = 0.05
    confidence: float = 0.95
    omega_range: tuple[float, float] = (6.0, 27.0)
    grid_step: float = 1.0
    resolution: float = 0.25
    initial_samples: int = 20
    batch: int = 40
    max_samples: int = 500
    allow_bistable: bool = False
    decisions_: dict[float, SpeedDecision] = field(default_factory=dict, init=False)

    def _validate(self) -> None:
        if not (math.isfinite(self.threshold) and self.threshold > 0):
            raise DesignError(f"threshold must be a positive severity, got {self.threshold}")
        if not (0 < self.risk < 1):
            raise DesignError(f"risk must lie strictly between 0 and 1, got {self.risk}")
        if not (0.5 <= self.confidence < 1):
            raise DesignError(f"confidence must lie in [0.5, 1), got {self.confidence}")
        low, high = self.omega_range
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
            raise DesignError(
                f"the speed range {low}:{high} is empty or reversed; give LOW:HIGH with "
                "0 < LOW < HIGH rad/s"
            )
        if not (self.grid_step > 0 and self.resolution > 0):
            raise DesignError("grid_step and resolution must be positive")
        if not (1 <= self.initial_samples <= self.max_samples and self.batch >= 1):
            raise DesignError("need 1 <= initial_samples <= max_samples and batch >= 1")
        # With no exceedance at all the upper bound is z^2 / (n + z^2): the cap must allow it to
        # reach the risk, or no speed could ever be declared safe.
        z = float(scipy.stats.norm.ppf(self.confidence))
        needed = math.ceil(z * z * (1 - self.risk) / self.risk)
        if self.max_samples < needed:
            raise DesignError(
                f"max_samples = {self.max_samples} cannot certify a risk of {self.risk:g} at "
                f"{self.confidence:g} confidence even with no severe draw (needs >= {needed})"
            )

    # ------------------------------------------------------------------ search
    def decide(self, sampler: CommonRandomSampler, omega: float,
               changes: dict[str, float] | None = None) -> SpeedDecision:
        """Sample at ``omega`` until the bounds decide (or the cap is reached)."""
        omega = round(float(omega), 9)
        n = self.initial_samples
        while True:
            gammas = sampler.gammas(omega, n, changes)
            # A failed run has unknown severity: counted as severe (conservative).
            exceed = int(np.sum(~(gammas <= self.threshold)))
            low, high = one_sided_bounds(exceed, n, self.confidence)
            if high <= self.risk:
                state = SAFE
            elif low > self.risk:
                state = UNSAFE
            elif n >= self.max_samples:
                state = UNDECIDED
            else:
                n = min(n + self.batch, self.max_samples)
                continue
            decision = SpeedDecision(omega, n, exceed, exceed / n, low, high, state)
            if state == SAFE:
                self._check_bistability(sampler, decision)
            self.decisions_[omega] = decision
            logger.info("Omega = %g: %d/%d severe, P in [%.3f, %.3f]: %s", omega, exceed, n,
                        low, high, state)
            return decision

    def _check_bistability(self, sampler: CommonRandomSampler, decision: SpeedDecision) -> None:
        """Mark a safe speed bistable (not safe) unless :attr:`allow_bistable`."""
        check = getattr(sampler, "bistability", None)
        if check is None:
            return
        result = check(decision.omega, self.threshold)
        if result is None:
            return
        decision.bistability = result.to_dict()
        if result.bistable:
            logger.warning("Omega = %g rad/s is bistable: %s", decision.omega, result.describe())
            if not self.allow_bistable:
                decision.state = BISTABLE

    def fit(self, sampler: CommonRandomSampler,
            progress: Callable[[str], None] | None = None) -> RobustSpeed:
        """Run the search; fills the attributes ending in ``_``."""
        self._validate()
        self.decisions_ = {}
        say = progress or (lambda message: None)
        low, high = self.omega_range
        count = int(math.floor((high - low) / self.grid_step + 1e-9)) + 1
        grid = [round(low + k * self.grid_step, 9) for k in range(count)]
        if grid[-1] < high - 1e-9:
            grid.append(float(high))
        for omega in grid:
            decision = self.decide(sampler, omega)
            say(f"scan {omega:g} rad/s: {decision.exceedances}/{decision.samples} severe "
                f"-> {decision.state}")
        # Refine every boundary between neighbouring grid speeds of different safety.
        for left, right in zip(grid[:-1], grid[1:], strict=True):
            a_safe = self.decisions_[left].state == SAFE
            b_safe = self.decisions_[right].state == SAFE
            if a_safe == b_safe:
                continue
            a, b = left, right
            while b - a > self.resolution + 1e-9:
                middle = round(0.5 * (a + b), 9)
                decision = self.decide(sampler, middle)
                say(f"bisect {middle:g} rad/s: {decision.exceedances}/{decision.samples} "
                    f"severe -> {decision.state}")
                if (decision.state == SAFE) == a_safe:
                    a = middle
                else:
                    b = middle
        self.realizations_ = sampler.computed
        self.failed_realizations_ = sampler.failed
        self.bistable_speeds_ = sorted(w for w, d in self.decisions_.items()
                                       if d.bistability and d.bistability["bistable"])
        self._summarise()
        return self

    def _summarise(self) -> None:
        speeds = sorted(self.decisions_)
        safe = [self.decisions_[w].state == SAFE for w in speeds]
        intervals: list[SafeInterval] = []
        k = 0
        while k < len(speeds):
            if not safe[k]:
                k += 1
                continue
            start = k
            while k + 1 < len(speeds) and safe[k + 1]:
                k += 1
            start_bracket = (speeds[start - 1], speeds[start]) if start > 0 else None
            end_bracket = (speeds[k], speeds[k + 1]) if k + 1 < len(speeds) else None
            intervals.append(SafeInterval(speeds[start], speeds[k], start_bracket, end_bracket))
            k += 1
        self.safe_intervals_ = intervals
        low, high = self.omega_range
        grid_count = int(math.floor((high - low) / self.resolution + 1e-9)) + 1
        self.grid_realizations_ = grid_count * self.max_samples
        if not intervals:
            self.status_ = "none"
            self.omega_star_ = self.omega_star_low_ = self.omega_star_high_ = None
            self.p_at_omega_star_ = None
            return
        first = intervals[0]
        self.omega_star_ = first.start
        if first.start_bracket is None:
            self.status_ = "range-start"
            self.omega_star_low_ = None
            self.omega_star_high_ = first.start
        else:
            self.status_ = "found"
            self.omega_star_low_, self.omega_star_high_ = first.start_bracket
        decision = self.decisions_[first.start]
        self.p_at_omega_star_ = {"p_hat": decision.p_hat, "p_low": decision.p_low,
                                 "p_high": decision.p_high, "samples": decision.samples}

    # ------------------------------------------------------------------ reporting
    def message(self) -> str:
        """The answer in one or two sentences."""
        threshold, risk = self.threshold, self.risk
        low, high = self.omega_range
        if self.status_ == "none":
            return (f"No speed in {low:g}-{high:g} rad/s keeps P(gamma > {threshold:g}) below "
                    f"{risk:g} at {self.confidence:g} confidence: every speed visited is unsafe "
                    "or undecided. Widen the range, or change the design.")
        intervals = ", ".join(f"{i.start:g}-{i.end:g}" for i in self.safe_intervals_)
        if self.status_ == "range-start":
            return (f"The lowest safe speed is the bottom of the searched range, {low:g} rad/s "
                    f"(lower speeds were not searched: extend the range downwards to find the "
                    f"real minimum). Safe speeds found: {intervals} rad/s.")
        return (f"Lowest safe speed {self.omega_star_:g} rad/s (the boundary lies between "
                f"{self.omega_star_low_:g} and {self.omega_star_high_:g} rad/s). Safe speeds "
                f"found: {intervals} rad/s.")

    def to_dict(self, deterministic_threshold: float | None = None) -> dict:
        return {
            "omega_star": self.omega_star_,
            "omega_star_low": self.omega_star_low_,
            "omega_star_high": self.omega_star_high_,
            "p_at_omega_star": self.p_at_omega_star_,
            "status": self.status_,
            "message": self.message(),
            "safe_intervals": [i.to_dict() for i in self.safe_intervals_],
            "realizations": self.realizations_,
            "failed_realizations": self.failed_realizations_,
            "grid_realizations": self.grid_realizations_,
            "grid_description": (
                f"a full grid at the same resolution ({self.resolution:g} rad/s) with "
                f"{self.max_samples} samples per speed"
            ),
            "deterministic_threshold": deterministic_threshold,
            "threshold": self.threshold,
            "risk": self.risk,
            "confidence": self.confidence,
            "omega_range": list(self.omega_range),
            "bistable_speeds": list(getattr(self, "bistable_speeds_", [])),
            "bistable_allowed": self.allow_bistable,
            "decisions": [self.decisions_[w].to_dict() for w in sorted(self.decisions_)],
        }


def deterministic_threshold(sampler: CommonRandomSampler, omegas: list[float],
                            threshold: float) -> dict:
    """Where the deterministic gamma crosses ``threshold`` on the grid ``omegas``.

    Returns ``falls_below_at`` (the speed above which gamma stays below the threshold, the
    paper's "deterministic threshold"; None when gamma does not end below it), ``rises_above_at``
    (the speed above which gamma stays above it, when gamma rises with the speed), and the
    gammas. Crossings are interpolated linearly between grid speeds.
    """
    gammas = [sampler.deterministic_gamma(w) for w in omegas]
    below = [g <= threshold for g in gammas]

    def crossing(k: int) -> float:
        g0, g1, w0, w1 = gammas[k], gammas[k + 1], omegas[k], omegas[k + 1]
        return float(w0 + (g0 - threshold) / (g0 - g1) * (w1 - w0))

    falls = rises = None
    if below[-1]:
        last_above = max((k for k, b in enumerate(below) if not b), default=None)
        falls = omegas[0] if last_above is None else crossing(last_above)
    else:
        last_below = max((k for k, b in enumerate(below) if b), default=None)
        rises = None if last_below is None else crossing(last_below)
    return {"falls_below_at": falls, "rises_above_at": rises,
            "gamma": dict(zip([float(w) for w in omegas], gammas, strict=True))}
