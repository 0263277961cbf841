"""Where compiled code lives and which C compiler builds it.

Both the simulator (the integrator kernels) and the identification (CasADi's JIT of the
per-sample loss) compile C. They share the cache root and the compiler choice, so this sits at
the bottom of the package instead of one of them importing the other.

Cache root: ``$DRILLID_CACHE_DIR``'s parent folder holds ``kernels`` (that folder itself) and
``jit``; without the variable, ``~/.cache/drillid/kernels`` and ``~/.cache/drillid/jit``.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

from drillid.errors import CompileError

__all__ = ["build_shared_library", "find_compiler", "jit_dir", "kernel_cache_dir"]


def kernel_cache_dir() -> Path:
    """The folder of compiled integrator kernels (created if missing)."""
    root = os.environ.get("DRILLID_CACHE_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "drillid" / "kernels"
    path.mkdir(parents=True, exist_ok=True)
    return path


def jit_dir() -> Path:
    """The folder for CasADi's JIT build files, beside the kernel cache (created if missing)."""
    path = kernel_cache_dir().parent / "jit"
    path.mkdir(parents=True, exist_ok=True)
    return path


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set (it may be a missing program), else cc/gcc/clang."""
    chosen = os.environ.get("CC")
    if chosen is not None:
        first = shlex.split(chosen)[0] if chosen.strip() else ""
        return chosen if first and shutil.which(first) else None
    for candidate in ("cc", "gcc", "clang"):
        if shutil.which(candidate):
            return candidate
    return None


def build_shared_library(sources: Mapping[str, str], main: str, compiler: str,
                         flags: Sequence[str], path: Path, what: str,
                         timeout_s: float = 600.0) -> None:
    """Compile ``main`` (one of ``sources``: file name -> text) into the library ``path``.

    The files are written to a temporary folder beside ``path`` and the library is renamed into
    place (atomic: a process loading it, on this machine or through a cache folder shared with
    others, sees either no file or the complete one).

    Raises
    ------
    CompileError
        When the compiler cannot be run or fails; the message names ``what`` was built, the
        command and the compiler's last output.
    """
    with tempfile.TemporaryDirectory(dir=path.parent) as build:
        build_path = Path(build)
        for name, text in sources.items():
            (build_path / name).write_text(text)
        output = build_path / "library.so"
        command = [*shlex.split(compiler), *flags, main, "-o", str(output), "-lm"]
        try:
            completed = subprocess.run(
                command, cwd=build_path, capture_output=True, text=True, timeout=timeout_s
            )
        except (OSError, subprocess.TimeoutExpired) as error:
            raise CompileError(f"running the C compiler {compiler!r} failed: {error}") from None
        if completed.returncode != 0:
            raise CompileError(
                f"the C compiler failed on {what} ({' '.join(command)}):\n"
                f"{completed.stderr[-2000:]}"
            )
        os.replace(output, path)
