"""Independent twin-record generator for the tests of ``drillid``.

This package simulates the field drill string of the stochastic hysteretic bit-rock paper
(torsional finite-element bar, modal reduction, hysteretic bit-rock law with a multiplicative
Gaussian process, Eq. (1)-(16)) and writes what a downhole sensor would record, together with
the hidden truth used to produce it.

It is written from the paper text alone and deliberately shares **no code, constants module or
conventions** with ``drillid``: it imports only NumPy, SciPy and pandas, so that a bug in the
package under test cannot be reproduced by the generator that is used to check it.
"""

from tests.twins.generator import (
    CANONICAL_COLUMNS,
    FULL_STICK_LAW,
    PAPER_LAW,
    PAPER_PSD,
    TwinSpec,
    TwinTruth,
    eta_psd,
    eta_variance,
    law_torque,
    make_record,
    natural_frequencies,
    severity_factor,
    simulate_deterministic,
    synthesize_eta,
    write_record,
)

__all__ = [
    "CANONICAL_COLUMNS",
    "FULL_STICK_LAW",
    "PAPER_LAW",
    "PAPER_PSD",
    "TwinSpec",
    "TwinTruth",
    "eta_psd",
    "eta_variance",
    "law_torque",
    "make_record",
    "natural_frequencies",
    "severity_factor",
    "simulate_deterministic",
    "synthesize_eta",
    "write_record",
]
