"""Plan of a Monte Carlo stability sweep: the Omega grid, the seeds and the configuration hash.

Seed policy
-----------
Realization ``(i, j)`` (the ``i``-th speed of the grid, the ``j``-th sample) uses
``realization_seed(root_seed, i, j)``: a :class:`numpy.random.SeedSequence` child fixed by its
position alone. Results therefore never depend on the number of workers, the task size, the
executor or the order of execution, and a resumed sweep draws exactly the realizations an
uninterrupted one would. The ``seed`` column of the results spells the path ``"root/i/j"``.

Configuration hash
------------------
Everything that changes a stored realization (law values, PSD, string, grid, duration,
steady-state window, stick threshold, scheme, time steps, root seed, drillid's version) is part
of :meth:`SweepConfig.identity`; a results folder written with another identity is refused.
The number of samples is not part of it: rerunning with more samples extends a sweep. The
exceedance threshold only enters the statistics and is not part of it either.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drillid import __version__
from drillid.errors import ConfigError, SweepError
from drillid.model.law import BitRockLaw
from drillid.model.params_io import ModelParameters
from drillid.model.psd import PSDModel, psd_from_dict
from drillid.model.string import StringDescription
from drillid.simulate.convergence import (
    AUTO,
    DEFAULT_CHECK_DURATION,
    StepChoice,
    resolve_step,
)
from drillid.simulate.metrics import STICK_THRESHOLD_RAD_S
from drillid.simulate.start import DEFAULT_START, start_for
from drillid.simulate.stochastic import (
    MONTE_CARLO_MAX_ITER,
    RealizationOutcome,
    StochasticSimulator,
)

__all__ = ["SweepConfig", "Task", "omega_grid", "seed_label", "make_tasks"]


def omega_grid(start: float, stop: float, step: float) -> list[float]:
    """Speeds ``start, start + step, ...`` up to ``stop`` inclusive [rad/s].

    Values are rounded to 10 decimals so that ``6:27:0.1`` does not accumulate round-off (the
    grid is part of the configuration hash).
    """
    for label, value in (("start", start), ("stop", stop), ("step", step)):
        if not math.isfinite(value):
            raise SweepError(f"Omega range {label} must be finite, got {value}")
    if not stop >= start:
        raise SweepError(
            f"Omega range {start:g}:{stop:g} is reversed or empty: STOP must be >= START "
            "(for example --omega 6:27:1)"
        )
    if not step > 0:
        raise SweepError(f"Omega step must be positive, got {step:g} (for example 6:27:1)")
    if not start > 0:
        raise SweepError(f"Omega must be a positive top speed in rad/s, got start = {start:g}")
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    return [round(start + k * step, 10) for k in range(count)]


def seed_label(root_seed: int, omega_index: int, sample: int) -> str:
    """``"root/i/j"``: reproduce with ``realization_seed(root, i, j)``."""
    return f"{root_seed}/{omega_index}/{sample}"


@dataclass
class SweepConfig:
    """Everything that defines a sweep.

    Parameters
    ----------
    string, law, values, psd
        The model (string, law structure and values, PSD of eta).
    omegas
        Top speeds [rad/s], strictly increasing.
    samples
        Realizations per speed (>= 1).
    duration
        Length of each run [s].
    root_seed
        Root of every realization's seed.
    steady_from
        Start of the steady-state window [s]; None: the second half of the run (t >= 1000 s
        for 2000-s runs), where the paper's Fig. 9 shows the steady state.
    stick_threshold
        Speed [rad/s] below which the bit counts as stuck.
    scheme, dt, output_dt, input_dt, max_iter
        Integrator settings (see :class:`drillid.simulate.runner.Simulator`). ``dt`` is
        ``"auto"`` by default: the largest step that keeps the deterministic gamma and period
        within 0.05 % of a converged reference at ``step_speeds``
        (:func:`drillid.simulate.convergence.choose_step`, cached), resolved when the config is
        made; ``step_choice`` keeps the evidence. None is the scheme's fixed default.
    step_speeds
        Speeds [rad/s] the step is checked at; default the grid's ends and middle.
    source
        Where the parameters came from (recorded, not hashed).
    start
        Initial state of every realization (:data:`drillid.simulate.start.STARTS`; default
        ``rest``, the string at rest when the top starts, Eq. 10).
    """

    string: StringDescription
    law: BitRockLaw
    values: dict[str, float]
    psd: PSDModel
    omegas: list[float]
    samples: int
    duration: float = 2000.0
    root_seed: int = 0
    steady_from: float | None = None
    stick_threshold: float = STICK_THRESHOLD_RAD_S
    scheme: str = "exponential"
    dt: float | str | None = AUTO
    output_dt: float = 0.02
    input_dt: float = 0.02
    max_iter: int = MONTE_CARLO_MAX_ITER
    source: dict[str, Any] = field(default_factory=dict)
    step_speeds: Sequence[float] | None = None
    step_choice: StepChoice | None = field(default=None, compare=False)
    start: str = DEFAULT_START

    def __post_init__(self) -> None:
        try:
            self.start = start_for(self.start, self.string.top_drive.clamped,
                                   self.string.top_drive.name)
        except ConfigError as error:
            raise SweepError(str(error)) from None
        self.values = self.law.parameters.resolve(self.values)
        omegas = [float(w) for w in self.omegas]
        if not omegas:
            raise SweepError("the Omega grid is empty: give at least one speed, e.g. 6:27:1")
        if any(not (math.isfinite(w) and w > 0) for w in omegas):
            raise SweepError(f"every Omega must be a positive finite speed in rad/s, got {omegas}")
        if any(b <= a for a, b in zip(omegas[:-1], omegas[1:], strict=False)):
            raise SweepError("the Omega grid must be strictly increasing without repeats")
        self.omegas = omegas
        if isinstance(self.samples, bool) or int(self.samples) != self.samples:
            raise SweepError(f"samples must be a whole number, got {self.samples!r}")
        self.samples = int(self.samples)
        if self.samples < 1:
            raise SweepError(f"samples must be at least 1, got {self.samples} (the paper uses 500)")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise SweepError(f"duration must be a positive number of seconds, got {self.duration}")
        start = 0.5 * self.duration if self.steady_from is None else float(self.steady_from)
        if not (0 <= start < self.duration - 10 * self.output_dt):
            raise SweepError(
                f"steady_from = {start:g} s must lie inside the run [0, {self.duration:g}) s "
                "with room for a window"
            )
        if isinstance(self.root_seed, bool) or int(self.root_seed) != self.root_seed \
                or self.root_seed < 0:
            raise SweepError(f"the root seed must be a non-negative integer, got {self.root_seed}")
        self.root_seed = int(self.root_seed)
        if not isinstance(self.psd, PSDModel):
            raise SweepError(
                "the parameters have no PSD of eta (a [psd] table): a stochastic sweep needs "
                "one; copy it from calibration/paper.toml"
            )
        if isinstance(self.dt, str):
            speeds = self.omegas if self.step_speeds is None else list(self.step_speeds)
            try:
                self.dt, self.step_choice = resolve_step(
                    self.dt, self.string, self.law, self.values, speeds, scheme=self.scheme,
                    output_dt=self.output_dt, input_dt=self.input_dt,
                    duration=min(DEFAULT_CHECK_DURATION, float(self.duration)))
            except ConfigError as error:
                raise SweepError(str(error)) from None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_parameters(cls, model: ModelParameters, string: StringDescription,
                        omegas: Sequence[float], samples: int, **options: Any) -> SweepConfig:
        """The config of a parameter file (:class:`ModelParameters`) and a string."""
        if model.psd is None:
            where = f" {model.path}" if model.path else ""
            raise SweepError(
                f"the parameter file{where} has no [psd] table: a stochastic sweep needs the PSD "
                "of eta; add one (see calibration/paper.toml)"
            )
        source = {"params": str(model.path) if model.path else "paper (built in)",
                  "string": string.source or string.name}
        return cls(string=string, law=model.law, values=dict(model.values), psd=model.psd,
                   omegas=list(omegas), samples=samples, source=source, **options)

    # ------------------------------------------------------------------ identity
    def identity(self) -> dict[str, Any]:
        """The JSON-ready description whose hash guards a results folder."""
        identity = {
            "drillid_version": __version__,
            "string": self.string.structure_key(),
            "law": {"effects": self.law.effect_names,
                    "values": {k: float(v) for k, v in self.values.items()}},
            "psd": self.psd.to_dict(),
            "omegas": self.omegas,
            "duration_s": float(self.duration),
            "root_seed": self.root_seed,
            "steady_from_s": float(self.window_start),
            "stick_threshold_rad_s": float(self.stick_threshold),
            "scheme": self.scheme,
            "dt_s": None if self.dt is None else float(self.dt),
            "output_dt_s": float(self.output_dt),
            "input_dt_s": float(self.input_dt),
            "max_iter": int(self.max_iter),
        }
        # Only another start enters the identity, so the folders of runs from rest keep the
        # hash they had before starts were named.
        if self.start != DEFAULT_START:
            identity["start"] = self.start
        return identity

    @property
    def window_start(self) -> float:
        return 0.5 * self.duration if self.steady_from is None else float(self.steady_from)

    def config_hash(self) -> str:
        payload = json.dumps(self.identity(), sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    def to_document(self) -> dict[str, Any]:
        """What ``config.json`` holds: the identity, its hash, samples and sources."""
        document = {"config_hash": self.config_hash(), "identity": self.identity(),
                    "samples": self.samples, "source": self.source}
        if self.step_choice is not None:
            document["step_choice"] = self.step_choice.to_dict()
        return document

    # ------------------------------------------------------------------ work
    def simulation_spec(self) -> SimulationSpec:
        return SimulationSpec(
            string=self.string, law=self.law, values=dict(self.values), psd=self.psd.to_dict(),
            duration=float(self.duration), root_seed=self.root_seed,
            steady_from=self.window_start, stick_threshold=float(self.stick_threshold),
            scheme=self.scheme, dt=self.dt, output_dt=float(self.output_dt),
            input_dt=float(self.input_dt), max_iter=int(self.max_iter), key=self.config_hash(),
            start=self.start,
        )

    def items(self) -> Iterator[tuple[int, int]]:
        """Every (omega_index, sample), sample-major: realization j of every speed comes
        before realization j + 1 of any, so a partial sweep covers the whole grid."""
        for sample in range(self.samples):
            for index in range(len(self.omegas)):
                yield index, sample


@dataclass(frozen=True)
class SimulationSpec:
    """The picklable part of a config a worker needs to build its simulator."""

    string: StringDescription
    law: BitRockLaw
    values: dict[str, float]
    psd: dict[str, Any]
    duration: float
    root_seed: int
    steady_from: float
    stick_threshold: float
    scheme: str
    dt: float | None
    output_dt: float
    input_dt: float
    max_iter: int
    key: str
    start: str = DEFAULT_START

    def realize(self, simulator: StochasticSimulator, omega: float, sample: int,
                seed: Any) -> RealizationOutcome:
        """Realization ``sample`` at ``omega`` on the worker's ``simulator`` (a spec that
        varies the parameters from realization to realization overrides this)."""
        return simulator.realization(omega, self.duration, seed)

    def build(self) -> StochasticSimulator:
        return StochasticSimulator(
            self.string, self.law, self.values, psd_from_dict(self.psd), scheme=self.scheme,
            dt=self.dt, output_dt=self.output_dt, max_iter=self.max_iter,
            input_dt=self.input_dt, steady_from=self.steady_from,
            stick_threshold=self.stick_threshold, start=self.start,
        )


@dataclass(frozen=True)
class Task:
    """A batch of realizations for one worker call: ``items`` are (omega_index, omega, sample)."""

    task_id: int
    items: tuple[tuple[int, float, int], ...]


def make_tasks(config: SweepConfig, pending: Sequence[tuple[int, int]], chunk: int
               ) -> list[Task]:
    """Split the pending (omega_index, sample) pairs into tasks of ``chunk`` realizations."""
    if int(chunk) != chunk or chunk < 1:
        raise SweepError(f"realizations per task must be a positive integer, got {chunk}")
    items = [(i, config.omegas[i], j) for i, j in pending]
    return [Task(k, tuple(items[s:s + int(chunk)]))
            for k, s in enumerate(range(0, len(items), int(chunk)))]


def default_chunk(n_pending: int, workers: int) -> int:
    """Realizations per task: about 8 tasks per worker (smooth progress, small loss when
    interrupted), at most 25 (about 3 s of work each at 2000 s per run), at least 1."""
    return int(np.clip(math.ceil(n_pending / max(8 * workers, 1)), 1, 25))
