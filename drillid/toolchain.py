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
from pathlib import Path

__all__ = ["find_compiler", "jit_dir", "kernel_cache_dir"]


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
