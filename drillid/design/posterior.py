"""Design under both uncertainties: posterior parameter draws and eta.

:class:`PosteriorSampler` is a :class:`~drillid.design.sampler.CommonRandomSampler` whose
realization ``j`` uses posterior draw ``k(j) = (j // etas_per_draw) mod K`` of the law's and
the PSD's parameters and the eta of seed ``j``. Both are the same at every design point, so
the differences between points stay free of sampling noise (common random numbers, as for eta
alone), and each draw carries ``etas_per_draw`` realizations of eta, so the variance of the
severity splits into the part the parameters cause and the part eta causes (law of total
variance, one-way random-effects estimator: :func:`variance_decomposition`).

A design change of a law parameter (robust-design's WOB scale on ``b0``) scales each draw's
value by the factor it applies to the point estimate's.
"""

from __future__ import annotations

import hashlib
import logging
import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from drillid.design.sampler import CommonRandomSampler
from drillid.errors import DesignError
from drillid.model.draws import ParameterDraws
from drillid.model.psd import PaperPSD
from drillid.simulate.stochastic import RealizationOutcome, StochasticSimulator
from drillid.sweep.plan import SimulationSpec

logger = logging.getLogger(__name__)

__all__ = ["DEFAULT_ETAS_PER_DRAW", "PosteriorSampler", "PosteriorSpec", "risk_sources",
           "variance_decomposition"]

#: Realizations of eta per parameter draw (five: enough for the within-draw variance, and
#: 100 draws for the 500 realizations of a speed).
DEFAULT_ETAS_PER_DRAW = 5

# Per-worker simulators of the draws (their eta generators hold FFT plans): the most recent
# few are kept.
_DRAWN: OrderedDict[tuple, StochasticSimulator] = OrderedDict()
_DRAWN_SIZE = 16


@dataclass(frozen=True)
class PosteriorSpec(SimulationSpec):
    """A simulation spec whose realization ``j`` uses parameter draw ``k(j)``.

    Attributes
    ----------
    draws_law
        Per draw, the law's values in the law's parameter order.
    draws_psd
        Per draw, the PSD's ``f0, A0, a, b``.
    etas_per_draw
        Realizations of eta per draw.
    factors
        ``(name, factor)`` multiplying each draw's value (design changes of law parameters).
    psd_scale
        Multiplier of eta's standard deviation.
    draws_key
        Digest of the draws (a worker's cache of drawn simulators is keyed by it).
    """

    draws_law: tuple[tuple[float, ...], ...] = ()
    draws_psd: tuple[tuple[float, float, float, float], ...] = ()
    etas_per_draw: int = DEFAULT_ETAS_PER_DRAW
    factors: tuple[tuple[str, float], ...] = ()
    psd_scale: float = 1.0
    draws_key: str = ""

    def draw_of(self, sample: int) -> int:
        """The draw realization ``sample`` uses."""
        return (int(sample) // self.etas_per_draw) % len(self.draws_law)

    def realize(self, simulator: StochasticSimulator, omega: float, sample: int,
                seed: Any) -> RealizationOutcome:
        k = self.draw_of(sample)
        key = (self.key, self.draws_key, k, self.factors, self.psd_scale)
        drawn = _DRAWN.get(key)
        if drawn is None:
            names = simulator.law.parameters.names
            values = dict(zip(names, self.draws_law[k], strict=True))
            for name, factor in self.factors:
                values[name] *= factor
            f0, a0, a, b = self.draws_psd[k]
            drawn = StochasticSimulator(
                self.string, self.law, values, PaperPSD(f0=f0, A0=a0, a=a, b=b,
                                                        scale=self.psd_scale),
                input_dt=self.input_dt, steady_from=self.steady_from,
                stick_threshold=self.stick_threshold, simulator=simulator.simulator,
                start=self.start)
            _DRAWN[key] = drawn
            while len(_DRAWN) > _DRAWN_SIZE:
                _DRAWN.popitem(last=False)
        else:
            _DRAWN.move_to_end(key)
        return drawn.realization(omega, self.duration, seed)


class PosteriorSampler(CommonRandomSampler):
    """Severity realizations over posterior draws and eta, with common random numbers.

    Parameters
    ----------
    draws
        The posterior draws (validated against the parameters' law).
    etas_per_draw
        Realizations of eta per draw.
    **kwargs
        As :class:`~drillid.design.sampler.CommonRandomSampler` (its ``parameters`` are the
        point estimate: they set the time step, and the deterministic runs and bistability
        checks of the base class are theirs, since a spec's own values are the point
        estimate's and only :meth:`PosteriorSpec.realize` draws).
    """

    def __init__(self, draws: ParameterDraws, etas_per_draw: int = DEFAULT_ETAS_PER_DRAW,
                 **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if isinstance(etas_per_draw, bool) or int(etas_per_draw) != etas_per_draw \
                or etas_per_draw < 1:
            raise DesignError(f"etas_per_draw must be a positive integer, got {etas_per_draw}")
        if type(self.parameters.psd) is not PaperPSD:
            raise DesignError("posterior draws hold the parameters of Eq. (15)'s PSD; the "
                              f"parameter file's PSD is {type(self.parameters.psd).__name__}")
        law = self.parameters.law
        self.draws = draws.check(law)
        self.etas_per_draw = int(etas_per_draw)
        names = list(law.parameters.names)
        frame = draws.frame
        self._law_rows = tuple(tuple(float(v) for v in row)
                               for row in frame[names].to_numpy(dtype=float))
        self._psd_rows = tuple(tuple(float(v) for v in row)
                               for row in frame[["f0", "A0", "a", "b"]].to_numpy(dtype=float))
        self.draws_used: set[int] = set()
        digest = hashlib.sha256(repr((self._law_rows, self._psd_rows)).encode())
        self._draws_key = digest.hexdigest()[:16]

    @classmethod
    def like(cls, draws: ParameterDraws, sampler: CommonRandomSampler,
             etas_per_draw: int = DEFAULT_ETAS_PER_DRAW) -> PosteriorSampler:
        """A posterior sampler with the settings of ``sampler`` (whose parameters are the
        point estimate), on the same executor."""
        return cls(draws, etas_per_draw, parameters=sampler.parameters, string=sampler.string,
                   duration=sampler.duration, root_seed=sampler.root_seed,
                   executor=sampler.executor, psd_scale=sampler.psd_scale,
                   step_speeds=sampler.step_speeds, start=sampler.start)

    def describe(self, source: str) -> dict[str, Any]:
        """Plain-value description of the draws used (for JSON)."""
        metadata = self.draws.metadata
        return {"file": source, "draws": self.draws.n, "draws_used": len(self.draws_used),
                "etas_per_draw": self.etas_per_draw, "converged": self.draws.converged,
                "method": metadata.get("method"), "not_drawn": metadata.get("not_drawn")}

    def _spec(self, changes: Mapping[str, float], drive: Mapping[str, float] | None = None):
        key = ("posterior", tuple(sorted(changes.items())),
               tuple(sorted((drive or {}).items())))
        if key not in self._specs:
            base = self.parameters.values
            factors = []
            for name, value in changes.items():
                if base.get(name, 0.0) == 0.0:
                    raise DesignError(f"a design change of {name} cannot be carried to the "
                                      f"posterior draws: its point value is 0")
                factors.append((name, float(value) / float(base[name])))
            spec = self._config(base, self._step(), drive).simulation_spec()
            fields = {name: getattr(spec, name) for name in spec.__dataclass_fields__}
            self._specs[key] = PosteriorSpec(
                **fields, draws_law=self._law_rows, draws_psd=self._psd_rows,
                etas_per_draw=self.etas_per_draw, factors=tuple(sorted(factors)),
                psd_scale=self.psd_scale, draws_key=self._draws_key)
        return self._specs[key]

    def gammas(self, omega: float, n: int, changes: Mapping[str, float] | None = None,
               drive: Mapping[str, float] | None = None) -> np.ndarray:
        needed = math.ceil(n / self.etas_per_draw)
        if needed > self.draws.n and not getattr(self, "_warned_wrap", False):
            self._warned_wrap = True
            logger.warning("%d realizations at %d per draw use %d draws, but the file holds "
                           "%d: draws are reused", n, self.etas_per_draw, needed, self.draws.n)
        self.draws_used.update(k % self.draws.n for k in range(needed))
        return super().gammas(omega, n, changes, drive)

    def groups(self, n: int) -> np.ndarray:
        """The draw of each of realizations 0..n-1."""
        return (np.arange(n) // self.etas_per_draw) % self.draws.n


def variance_decomposition(values: np.ndarray, groups: np.ndarray) -> dict[str, Any]:
    """How much of the variance of ``values`` the groups (parameter draws) cause.

    One-way random-effects analysis of variance (law of total variance,
    ``Var Y = Var E[Y | theta] + E Var[Y | theta]``): with ``m`` values per group, the
    between-group mean square estimates ``m Var E[Y | theta] + E Var[Y | theta]`` and the
    within-group mean square ``E Var[Y | theta]``. Only groups with every value present count.

    Returns
    -------
    dict
        ``parameters`` and ``eta`` (shares of the total, summing to 1; the parameters' share
        is clipped at 0 when sampling noise makes its estimate negative), ``total_variance``,
        ``groups`` and ``per_group``.
    """
    values = np.asarray(values, dtype=float)
    groups = np.asarray(groups)
    keys, counts = np.unique(groups, return_counts=True)
    m = int(counts.max()) if counts.size else 0
    full = [k for k, c in zip(keys, counts, strict=True) if c == m]
    table = np.array([values[groups == k] for k in full]) if full else np.zeros((0, 0))
    if m < 2 or len(full) < 2 or not np.all(np.isfinite(table)):
        return {"parameters": None, "eta": None, "total_variance": float(np.nanvar(values)),
                "groups": len(full), "per_group": m,
                "note": "needs at least two draws with two or more realizations each"}
    within = float(np.mean(np.var(table, axis=1, ddof=1)))
    between = float(np.var(table.mean(axis=1), ddof=1))
    parameter_part = max(between - within / m, 0.0)
    total = parameter_part + within
    if total <= 0:
        return {"parameters": 0.0, "eta": 0.0, "total_variance": 0.0, "groups": len(full),
                "per_group": m, "note": "no variance at all"}
    return {"parameters": parameter_part / total, "eta": within / total,
            "total_variance": total, "groups": len(full), "per_group": m}



def risk_sources(gammas: np.ndarray, groups: np.ndarray, threshold: float) -> dict[str, Any]:
    """Where the risk at a design point comes from: the parameters or eta.

    Decomposes the variance of the severity indicator ``1[gamma > threshold]`` and of gamma
    itself over the realizations (:func:`variance_decomposition`, the draws as groups).

    Parameters
    ----------
    gammas
        Gamma of realizations 0..n-1 at the point (NaN for a failed run: counted severe).
    groups
        The draw of each realization (:meth:`PosteriorSampler.groups`).
    threshold
        Severity threshold on gamma.
    """
    gammas = np.asarray(gammas, dtype=float)
    groups = np.asarray(groups)
    severe = (~(gammas <= threshold)).astype(float)
    keys = np.unique(groups)
    per_draw = np.array([float(np.mean(severe[groups == k])) for k in keys])
    return {
        "realizations": int(gammas.size), "draws": int(keys.size),
        "etas_per_draw": int(np.max(np.unique(groups, return_counts=True)[1])),
        "p_hat": float(np.mean(severe)),
        "severe": variance_decomposition(severe, groups),
        "gamma": variance_decomposition(gammas, groups),
        "draws_with_any_severe": float(np.mean(per_draw > 0)),
    }
