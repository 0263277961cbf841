"""Open-world discovery: where the unexplained residual lives, its form, an effect to add.

:class:`~drillid.diagnose.discovery.discover.Discovery` runs the whole analysis;
:func:`~drillid.diagnose.discovery.writer.write_effect` writes the form found as an effect
module. See the modules for each step: ``noise`` (the noise model and its surrogates),
``variables`` (what the record has or implies), ``dependence`` (where it lives), ``form``
(the sparse regression), ``budget`` (the residual budget), ``writer`` (the effect module).
"""

from drillid.diagnose.discovery.budget import ResidualBudget, residual_budget
from drillid.diagnose.discovery.dependence import DependenceSearch, Finding
from drillid.diagnose.discovery.discover import (
    Discovery,
    budget_of,
    discover_diagnosis,
    judged_record,
    record_validity,
)
from drillid.diagnose.discovery.form import DiscoveredForm, Term
from drillid.diagnose.discovery.noise import NoiseModel
from drillid.diagnose.discovery.writer import DEFAULT_EFFECT_NAME, write_effect

__all__ = ["DEFAULT_EFFECT_NAME", "DependenceSearch", "DiscoveredForm", "Discovery", "Finding",
           "NoiseModel", "ResidualBudget", "Term", "budget_of", "discover_diagnosis",
           "judged_record", "record_validity", "residual_budget", "write_effect"]
