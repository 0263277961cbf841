"""An independent reference for benchmark B1: the paper's scheme, written by hand in C.

Case B1 compares drillid's integrator with "a reference implemented in the benchmark itself".
drillid's integrator is CasADi-generated kernels looped over by ``drillid/simulate/driver.c``;
this reference is ``paper_loop.c`` beside this file: the paper's modified (semi-implicit) Euler
at dt = 0.512 ms with the bit torque implicit, the paper's hysteretic law (Eq. 11-12) and a
safeguarded Newton solve of the torque in every step, all written out with plain loops over the
modes. Nothing of drillid's code generation, kernels, driver or stepping code is used, so a
mistake there makes the two disagree instead of being copied.

What *is* taken from drillid is the input data: the modal frequencies, damping ratios, mode
shapes at the bit and initial modal velocities of :class:`~drillid.model.string.ReducedModel`,
the law's parameter values (defaults and bounds of the paper's law), and, to read the result,
:func:`drillid.simulate.metrics.analyse`, so gamma and the period are defined exactly as for
``Simulator(...).run(...).metrics()``.

The C file is compiled on first use with the system C compiler
(:func:`drillid.toolchain.find_compiler`) and cached in ``bench_paper_loop`` under
:func:`drillid.toolchain.kernel_cache_dir`, keyed by a hash of the source, compiler and flags.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from drillid.errors import CompileError, ConfigError, IntegratorBlowUpError, SimulationError
from drillid.model.law import BitRockLaw
from drillid.model.string import StringDescription
from drillid.simulate.metrics import ResponseMetrics, analyse
from drillid.toolchain import build_shared_library, find_compiler, kernel_cache_dir

__all__ = ["CFLAGS", "REFERENCE_DURATION_S", "REFERENCE_OMEGA", "PaperReferenceResult",
           "load_library", "reference_run_seconds", "run_paper_reference"]

#: Compiler flags of the reference library (``-lm`` is added at the end of the command).
CFLAGS = ("-O2", "-fPIC", "-shared")
#: Law parameters in the order ``paper_loop_run`` reads them.
LAW_ORDER = ("b0", "b1", "b2", "b3", "b4", "b5", "beta1", "beta2")
#: Length of the statistics vector (``PAPER_STATS`` in paper_loop.c).
N_STATS = 4
#: Cache subfolder of the compiled reference, beside drillid's own kernels.
CACHE_FOLDER = "bench_paper_loop"

#: B1's reference run, the yardstick of the other cases' ratios: the field string from rest at
#: this top speed [rad/s] for this simulated time [s], the paper's law at its printed values.
REFERENCE_OMEGA = 12.6
REFERENCE_DURATION_S = 2000.0

STATUS_OK, STATUS_NO_CONVERGENCE, STATUS_BLOWUP, STATUS_NONFINITE, STATUS_BAD_ALLOC = range(5)

_loaded: dict[str, ctypes.CDLL] = {}


@dataclass(frozen=True)
class PaperReferenceResult:
    """Bit speed of one reference run on the output grid, and what the run cost.

    Attributes
    ----------
    time
        Output times [s], from 0 every ``output_dt``.
    speed
        Bit speed [rad/s] at those times.
    omega
        The constant top speed [rad/s].
    dt_s
        Time step [s].
    wall_s
        Wall time of the C call alone [s] (``time.perf_counter``): no compilation, no set-up.
    steps
        Number of time steps.
    evaluations_per_step
        Residual evaluations of the implicit torque equation per step, on average.
    max_evaluations_in_step
        The largest number of residual evaluations in one step.
    """

    time: np.ndarray
    speed: np.ndarray
    omega: float
    dt_s: float
    wall_s: float
    steps: int
    evaluations_per_step: float
    max_evaluations_in_step: int

    def metrics(self, **options) -> ResponseMetrics:
        """Steady-state metrics by drillid's definitions (:func:`drillid.simulate.metrics.analyse`).

        ``options`` are those of ``analyse`` (``steady_from``, ``stick_threshold``, ...); the
        default window is the second half of the record, as for a drillid simulation result.
        """
        return analyse(self.time, self.speed, self.omega, **options)

    @property
    def gamma(self) -> float:
        """Severity ``(w_max - w_min) / (2 Omega)`` over the second half of the run."""
        return self.metrics().gamma

    @property
    def period_s(self) -> float | None:
        """Mean stick-slip period [s] over the second half (None without oscillation)."""
        return self.metrics().period_s


def c_source() -> str:
    """Text of ``paper_loop.c`` (shipped as package data)."""
    return resources.files("drillid.bench").joinpath("paper_loop.c").read_text()


def load_library() -> ctypes.CDLL:
    """Compile ``paper_loop.c`` (or find it in the cache) and load it.

    Raises
    ------
    CompileError
        When no C compiler is found, the compiler fails or the library cannot be loaded.
    """
    source = c_source()
    compiler = find_compiler()
    if compiler is None:
        raise CompileError(
            "no C compiler found: the B1 reference (drillid/bench/paper_loop.c) is compiled C. "
            "Install one (gcc or clang: `apt-get install gcc` on Debian/Ubuntu, "
            "`xcode-select --install` on macOS) or set the CC environment variable to a "
            "compiler command"
        )
    key = hashlib.sha256(
        "\n".join([source, compiler, " ".join(CFLAGS), sys.platform]).encode()
    ).hexdigest()[:20]
    if key in _loaded:
        return _loaded[key]
    folder = kernel_cache_dir() / CACHE_FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"paper_loop_{key}.so"
    if not path.exists():
        _build(source, compiler, path)
    try:
        library = ctypes.CDLL(str(path))
    except OSError as error:
        raise CompileError(f"cannot load the B1 reference library {path}: {error}") from None
    double_p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    run = library.paper_loop_run
    run.restype = ctypes.c_int
    run.argtypes = [
        ctypes.c_int, double_p, double_p, double_p, double_p, double_p, ctypes.c_double,
        double_p, ctypes.c_double, ctypes.c_long, ctypes.c_double, ctypes.c_int,
        ctypes.c_double, ctypes.c_long, ctypes.c_double, double_p, double_p,
    ]
    library.paper_loop_stats_length.restype = ctypes.c_int
    if library.paper_loop_stats_length() != N_STATS:
        raise CompileError(f"{path} was not built from this paper_loop.c; delete it")
    _loaded[key] = library
    return library


def _build(source: str, compiler: str, path: Path) -> None:
    """Compile ``source`` into ``path`` (renamed into place so no reader sees half a file)."""
    build_shared_library({"paper_loop.c": source}, "paper_loop.c", compiler, CFLAGS, path,
                         "the B1 reference", timeout_s=300.0)


def run_paper_reference(
    string: StringDescription,
    values: Mapping[str, float],
    omega: float,
    duration: float,
    dt: float = 0.512e-3,
    output_dt: float = 0.02,
    *,
    rtol: float = 1e-10,
    max_evaluations: int = 80,
) -> PaperReferenceResult:
    """Simulate the string with the hand-written paper scheme, from rest at top speed ``omega``.

    Parameters
    ----------
    string
        The drill string; its reduced model supplies the modal data.
    values
        Values of the paper's law parameters (``b0`` .. ``b5``, ``beta1``, ``beta2``); missing
        ones take the paper's defaults, as in ``Simulator.run``.
    omega
        Constant top-drive speed [rad/s].
    duration
        Simulated time [s].
    dt
        Time step [s] (the paper's 0.512 ms by default).
    output_dt
        Spacing of the recorded bit speed [s] (50 Hz by default).
    rtol
        Tolerance of the implicit torque equation, ``|R| <= rtol (1 + |T|)`` N m.
    max_evaluations
        Largest number of residual evaluations in one step.

    Returns
    -------
    PaperReferenceResult
        Bit speed on the output grid, wall time of the C loop and solver statistics.

    Raises
    ------
    ConfigError
        For a non-positive speed, duration or step, a step above the output spacing or beyond
        the scheme's stability limit, or law values out of bounds.
    CompileError
        When there is no C compiler or it fails.
    SimulationError
        When the torque equation does not converge in some step.
    IntegratorBlowUpError
        When the bit speed explodes or the law gives a non-finite torque.
    """
    for name, value in (("omega", omega), ("duration", duration), ("dt", dt),
                        ("output_dt", output_dt)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} must be a positive number, got {value!r}")
    if dt > output_dt * (1 + 1e-9):
        raise ConfigError(f"dt = {dt:g} s must not exceed the output spacing {output_dt:g} s")
    model = string.reduced
    frequencies = np.ascontiguousarray(model.omega_rad_s, dtype=float)
    damping = np.ascontiguousarray(model.damping, dtype=float)
    # Euler-Cromer with explicit stiffness and damping is stable for one mode while
    # (omega dt)^2 + 4 zeta omega dt < 4 (Jury's conditions on its 2x2 step matrix).
    x = frequencies * dt
    if np.any(x**2 + 4 * damping * x >= 4):
        worst = int(np.argmax(x**2 + 4 * damping * x))
        raise ConfigError(
            f"dt = {dt:g} s makes the explicit modal update unstable on mode {worst + 1} "
            f"({frequencies[worst] / (2 * math.pi):.4g} Hz); choose a smaller step"
        )
    resolved = BitRockLaw.named("paper").parameters.resolve(values)
    law_values = np.array([resolved[name] for name in LAW_ORDER], dtype=float)

    library = load_library()
    # The string at rest when the top drive starts: zero modal displacements, modal velocities
    # cancelling the frame's rotation (Eq. 10).
    q = np.zeros(model.modes)
    p = np.ascontiguousarray(omega * model.initial_velocity_per_omega, dtype=float)
    phi = np.ascontiguousarray(model.bit_shape, dtype=float)
    steps = int(math.ceil(duration / dt - 1e-9))
    rows = int(math.floor(duration / output_dt + 1e-9)) + 1
    speed = np.zeros(rows)
    stats = np.zeros(N_STATS)
    # Far beyond any physical bit speed, so only a numerical explosion reaches it.
    speed_limit = 50.0 * omega + 100.0
    started = time.perf_counter()
    status = library.paper_loop_run(
        model.modes, frequencies, damping, phi, q, p, float(omega), law_values, float(dt),
        steps, float(rtol), int(max_evaluations), speed_limit, rows, float(output_dt), speed,
        stats,
    )
    wall = time.perf_counter() - started
    if status != STATUS_OK:
        step = int(stats[2])
        where = f"t = {step * dt:.4g} s (step {step})"
        if status == STATUS_NO_CONVERGENCE:
            raise SimulationError(
                f"the B1 reference's torque equation did not converge at {where} within "
                f"{max_evaluations} evaluations; raise max_evaluations or check the law values"
            )
        if status in (STATUS_BLOWUP, STATUS_NONFINITE):
            raise IntegratorBlowUpError(
                f"the B1 reference blew up at {where}: the bit speed or torque became "
                "non-finite or left the plausible range; check the law values or the step"
            )
        raise SimulationError(f"the B1 reference failed with status {status}")
    return PaperReferenceResult(
        time=np.arange(rows) * output_dt,
        speed=speed,
        omega=float(omega),
        dt_s=float(dt),
        wall_s=wall,
        steps=steps,
        evaluations_per_step=float(stats[0]) / max(steps, 1),
        max_evaluations_in_step=int(stats[1]),
    )


def reference_run_seconds(repeats: int = 3) -> float:
    """Wall time of B1's reference run [s]: best of ``repeats`` after an untimed warm-up.

    The run is :data:`REFERENCE_DURATION_S` of the field string at :data:`REFERENCE_OMEGA`
    with the paper's law (:func:`run_paper_reference`, hand-written C, the paper's step). Cases
    that express a command's wall time as a multiple of it measure it in the same run.

    Parameters
    ----------
    repeats
        Timed runs; the fastest is returned (the least disturbed by other load).

    Returns
    -------
    float
        Seconds of the fastest run.
    """
    from drillid.model.params_io import ModelParameters
    from drillid.resources import FIELD_STRING, resource_path

    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    values = ModelParameters.paper().values
    run_paper_reference(string, values, REFERENCE_OMEGA, 10.0)  # compile, load and warm up
    return min(run_paper_reference(string, values, REFERENCE_OMEGA, REFERENCE_DURATION_S).wall_s
               for _ in range(max(int(repeats), 1)))
