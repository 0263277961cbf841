"""drillid: torsional stick-slip of drill strings.

Data flows one way: ``drillid.data`` -> ``drillid.model`` -> ``drillid.simulate``,
``drillid.identify``, ``drillid.diagnose`` -> ``drillid.sweep`` -> ``drillid.design``.
``drillid.cli``, ``drillid.plots``, ``drillid.reports`` and ``drillid.synth`` sit on the side
and call down, never up.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("drillid")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
