"""The project's exceptions.

Every error raised by library code derives from :class:`DrillidError`, so callers (the CLI in
particular) can catch one type and show its message. Messages name the problem and the fix.
"""

from __future__ import annotations


class DrillidError(Exception):
    """Base class of every error raised by drillid."""


class ConfigError(DrillidError, ValueError):
    """A configuration file, a parameter file or an argument is invalid."""


class DataError(DrillidError, ValueError):
    """Measurement data is missing, malformed or implausible."""


class CompileError(DrillidError, RuntimeError):
    """Generated C code could not be compiled or loaded."""


class SimulationError(DrillidError, RuntimeError):
    """A simulation could not be carried out."""


class IntegratorBlowUpError(SimulationError):
    """The integrator produced non-finite or exploding values (step too large, bad parameters)."""


class FitError(DrillidError, RuntimeError):
    """An identification problem failed (for instance Ipopt did not converge)."""


class SweepError(DrillidError, RuntimeError):
    """A Monte Carlo sweep could not be planned, run or resumed."""


class DesignError(DrillidError, RuntimeError):
    """A design optimisation could not be carried out."""
