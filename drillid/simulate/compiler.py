"""CasADi code generation, compilation with the system C compiler, and an on-disk cache.

The scheme's kernels are generated to C by :class:`casadi.CodeGenerator`, included by the fixed
driver (``driver.c``) and compiled into one shared library. The library is cached under a key
made of the generated source, the driver, the compiler and its flags, so a model with the same
structure (law, effects, scheme, number of modes, input channels) is compiled once per machine;
the numeric constants (string, damping, time step) and parameter values are run-time inputs and
never trigger a rebuild.

Cache folder: :func:`drillid.toolchain.kernel_cache_dir`.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import logging
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from drillid.errors import CompileError
from drillid.simulate.schemes import Kernels
from drillid.toolchain import build_shared_library, find_compiler, kernel_cache_dir

logger = logging.getLogger(__name__)

#: -fno-semantic-interposition lets the compiler inline the generated kernels (exported, so
#: otherwise called through the PLT) into the driver's loop: about 10 % of a run's time on the
#: paper's case (measured by case B1). No -march=native: a cache folder shared by several
#: machines of a cluster must not hold code only one of them can run.
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-semantic-interposition")
_loaded: dict[str, CompiledKernels] = {}


def generate_source(kernels: Kernels) -> str:
    """C source of the four kernels (CasADi code generation)."""
    with tempfile.TemporaryDirectory() as folder:
        generator = ca.CodeGenerator("drillid_kernels.c", {"with_header": False, "verbose": False})
        for function in kernels.functions():
            generator.add(function)
        generator.generate(folder + os.sep)
        return (Path(folder) / "drillid_kernels.c").read_text()


def driver_source() -> str:
    return resources.files("drillid.simulate").joinpath("driver.c").read_text()


@dataclass
class CompiledKernels:
    """A loaded shared library exposing ``drillid_run``."""

    path: Path
    key: str
    library: ctypes.CDLL
    n_state: int
    n_inputs: int
    n_constants: int
    compile_seconds: float
    cached: bool

    def __post_init__(self) -> None:
        double_p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        run = self.library.drillid_run
        run.restype = ctypes.c_int
        run.argtypes = [
            ctypes.c_long, ctypes.c_double, ctypes.c_double, double_p, ctypes.c_double,
            ctypes.c_long, ctypes.c_double, ctypes.c_double, ctypes.c_int, double_p,
            double_p, double_p, ctypes.c_double, ctypes.c_int, ctypes.c_double,
            ctypes.c_long, ctypes.c_double, ctypes.c_double, double_p, double_p, ctypes.c_int,
            ctypes.c_int,
        ]
        self.run = run


def compile_kernels(kernels: Kernels) -> CompiledKernels:
    """Generate, compile (or find in the cache) and load the library for ``kernels``.

    Raises
    ------
    CompileError
        When no C compiler is found or compilation fails. drillid's integrator is compiled C
        (see :mod:`drillid.simulate.runner`), so the message names how to get a compiler.
    """
    started = time.perf_counter()
    source = generate_source(kernels)
    driver = driver_source()
    compiler = find_compiler()
    if compiler is None:
        raise CompileError(
            "no C compiler found: drillid's integrator is compiled C. Install one (gcc or "
            "clang: `apt-get install gcc` on Debian/Ubuntu, `xcode-select --install` on macOS) "
            "or set the CC environment variable to a compiler command"
        )
    key = hashlib.sha256(
        "\n".join([source, driver, compiler, " ".join(CFLAGS), ca.__version__, sys.platform])
        .encode()
    ).hexdigest()[:20]
    if key in _loaded:
        return _loaded[key]
    folder = kernel_cache_dir()
    library_path = folder / f"drillid_{key}.so"
    cached = library_path.exists()
    if not cached:
        # One build per machine: the workers of one host wait for the first one's library
        # instead of each compiling it again (the rename keeps the file whole either way).
        with _build_lock(folder / f"drillid_{key}.lock"):
            cached = library_path.exists()
            if not cached:
                _build_library(source, driver, compiler, library_path)
                logger.info("compiled kernels %s in %.2f s", library_path.name,
                            time.perf_counter() - started)
    try:
        library = ctypes.CDLL(str(library_path))
    except OSError as error:
        raise CompileError(f"cannot load compiled kernels {library_path}: {error}") from None
    compiled = CompiledKernels(
        path=library_path, key=key, library=library, n_state=kernels.n_state,
        n_inputs=kernels.n_inputs, n_constants=kernels.n_constants,
        compile_seconds=time.perf_counter() - started, cached=cached,
    )
    _loaded[key] = compiled
    return compiled


def _build_library(source: str, driver: str, compiler: str, library_path: Path) -> None:
    """Compile ``driver`` (which includes ``source``) into ``library_path``."""
    build_shared_library({"drillid_kernels.c": source, "driver.c": driver}, "driver.c",
                         compiler, CFLAGS, library_path, "the integrator kernels")


@contextmanager
def _build_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (flock: released by the kernel if the process dies)."""
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def clear_loaded() -> None:
    """Forget libraries loaded in this process (tests and the cold-compile benchmark)."""
    _loaded.clear()
