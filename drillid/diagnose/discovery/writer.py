"""Write a discovered form as an effect module a user can read, edit and add.

The module is an ordinary drillid effect (:mod:`drillid.model.effects.base`): one class
registered under a validated name, its coefficients declared as parameters with units, bounds,
defaults (the values found) and a citation (the command that found them), its data constants
(a reference WOB, a step's position) in ``fixed`` and set by ``guess``, and the hooks the terms
need (``extra_torque``, ``torque_scale``, ``kinematics``). ``--effect-file FILE`` loads it in
``calibrate``, ``diagnose``, ``compare`` and ``simulate``; scored with ``--effects NAME`` it goes
through the same cross-validation and identifiability rules as the library's effects.
"""

from __future__ import annotations

import datetime
import keyword
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path

from drillid.diagnose.discovery.dependence import Finding
from drillid.diagnose.discovery.form import Constant, DiscoveredForm
from drillid.errors import ConfigError

__all__ = ["DEFAULT_EFFECT_NAME", "check_name", "effect_source", "write_effect"]

#: Registry name of a written effect when none is given.
DEFAULT_EFFECT_NAME = "discovered"
#: The coefficients' bounds are this many times the larger of their value and their 95 %
#: interval's half-width, on both sides of zero (a refit may move them far, never flip a
#: hook into nonsense).
BOUND_FACTOR = 10.0


def _class_name(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_") if part) or "Discovered"


def check_name(name: str) -> str:
    """``name`` if an effect module may be registered under it (an identifier, not a library
    effect's)."""
    if not (isinstance(name, str) and name.isidentifier() and not keyword.iskeyword(name)):
        raise ConfigError(f"the effect name {name!r} must be a Python identifier (letters, digits "
                          "and underscores, not starting with a digit), e.g. 'discovered'")
    from drillid.model.effects import EFFECTS

    if name in EFFECTS and not EFFECTS[name].__module__.startswith("drillid_user_effect"):
        raise ConfigError(f"{name!r} is the name of a library effect; choose another with "
                          "--effect-name")
    return name


def _bound(value: float, error: float, unit: str) -> float:
    size = max(abs(value), 1.96 * (error if math.isfinite(error) else 0.0))
    bound = BOUND_FACTOR * size if size > 0 else 1.0
    # A relative modulation or scale (unit 1) and a delay (s) may move to half of the torque
    # or half a second in a refit whatever its first value: a small sine beside a large cosine
    # is the phase, not a small effect.
    floor = {"1": 0.5, "s": 0.5}.get(unit, 0.0)
    return max(bound, floor)


def _constant_bounds(constant: Constant) -> tuple[float, float]:
    # A reference level or a half-span is a positive scale; a centre or a position is anywhere.
    if ("half_span" in constant.name or "reference" in constant.name) and constant.value > 0:
        return constant.value / 1e3, constant.value * 1e3
    return -1e12, 1e12


def _parameter_source(name: str, unit: str, default: float, lower: float, upper: float,
                      citation: str, description: str) -> str:
    """One ``parameter(...)`` entry, an argument a line (name, unit, default, lower, upper,
    citation, description), so the file reads at a glance and is edited one number at a
    time."""
    arguments = [repr(name), repr(unit), f"{default!r}", f"{lower!r}", f"{upper!r}", citation,
                 repr(description)]
    return ("        parameter(\n" + "".join(f"            {argument},\n"
                                             for argument in arguments) + "        ),")


def _guess_line(constant: Constant) -> str | None:
    rule = constant.rule
    if not rule:
        return None
    how, column = rule.split(" ", 1)
    if how == "median":
        return (f'            values["{constant.name}"] = float(np.median(column_of(data, '
                f'"{column}", self.name)))')
    if how == "centre":
        return (f'            values["{constant.name}"] = centre_and_half_span(column_of(data, '
                f'"{column}", self.name))[0]')
    if how == "half-span":
        return (f'            values["{constant.name}"] = centre_and_half_span(column_of(data, '
                f'"{column}", self.name))[1]')
    return None


def effect_source(form: DiscoveredForm, findings: Sequence[Finding], name: str,
                  command: str, record: str, version: str) -> str:
    """The source of the effect module (module docstring)."""
    name = check_name(name)
    if form.empty:
        raise ConfigError("the discovery selected no term, so there is no effect to write")
    today = datetime.date.today().isoformat()
    found_by = f"drillid diagnose --discover on {record} ({today}): {command}"
    requires = sorted({channel for term in form.terms for channel in term.requires})
    constants: dict[str, Constant] = {}
    for term in form.terms:
        for constant in term.constants:
            constants.setdefault(constant.name, constant)
    parameters = []
    for term, value, error in zip(form.terms, form.coefficients, form.std_errors, strict=True):
        bound = _bound(float(value), float(error), term.unit)
        parameters.append(_parameter_source(
            term.key, term.unit, float(value), -bound, bound, "FOUND_BY",
            f"{term.description} ({term.hook})"))
    for constant in constants.values():
        low, high = _constant_bounds(constant)
        parameters.append(_parameter_source(
            constant.name, constant.unit, constant.value, low, high,
            "FOUND_BY + ' (a data constant, held in fits)'", constant.description))
    hooks = []
    by_hook: dict[str, list] = {"extra_torque": [], "torque_scale": [], "kinematics": []}
    for term in form.terms:
        by_hook[term.hook].append(term)
    preamble = ("        w, a, t = inputs.speed, inputs.acceleration, inputs.time\n"
                "        ch = inputs.channels\n")
    if by_hook["torque_scale"]:
        body = " +\n                      ".join(
            f"p[{t.key!r}] * ({t.expression})" for t in by_hook["torque_scale"])
        hooks.append("    def torque_scale(self, inputs: Any, p: Any) -> Any:\n"
                     "        # The whole torque scales by 1 + the terms.\n" + preamble
                     + f"        return 1.0 + ({body})\n")
    if by_hook["extra_torque"]:
        body = " +\n                ".join(
            f"p[{t.key!r}] * ({t.expression})" for t in by_hook["extra_torque"])
        hooks.append("    def extra_torque(self, inputs: Any, p: Any) -> Any:\n"
                     "        # Torques added to the law's [N m].\n" + preamble
                     + f"        return ({body})\n")
    if by_hook["kinematics"]:
        keys = " + ".join(f"p[{t.key!r}]" for t in by_hook["kinematics"])
        hooks.append("    def kinematics(self, inputs: Any, p: Any) -> Any:\n"
                     "        # The speed channel is recorded late: the law sees the speed a\n"
                     "        # delay later, to first order w + delay * a.\n"
                     f"        delay = {keys}\n"
                     "        return inputs.speed + delay * inputs.acceleration, "
                     "inputs.acceleration\n")
    guesses = [line for line in (_guess_line(c) for c in constants.values()) if line]
    if guesses:
        hooks.insert(0, "    def guess(self, data: Any | None = None) -> dict[str, float]:\n"
                        "        # Data constants come from the record being fitted (held there).\n"
                        "        values = self.parameters.defaults()\n"
                        "        if data is not None:\n" + "\n".join(guesses) + "\n"
                        "        return values\n")
    def wrap(text: str, indent: str = "") -> str:
        return textwrap.fill(text, 96, initial_indent=indent,
                             subsequent_indent=" " * len(indent), break_on_hyphens=False,
                             break_long_words=False)

    finding_lines = "\n".join(wrap(finding.words(), "- ") for finding in findings) or "- (none)"
    not_writable = "\n".join(wrap(f"{key}: {why}", "- ")
                              for key, why in form.not_writable.items())
    summary = "; ".join(dict.fromkeys(t.description for t in form.terms))
    fixed = tuple(constants)
    docstring = (
        wrap(f'"""Discovered effect ``{name}``: {summary}.') + "\n\n"
        + wrap(f"Found by ``{command}`` on {record} ({today}, drillid {version}).") + "\n\n"
        "What the residual of the model depended on (variance explained out of sample,\n"
        "family-wise p-value):\n\n"
        f"{finding_lines}\n\n"
        "The form (sparse regression of the residual; values with 95 % intervals):\n\n"
        f"    {form.formula()}\n\n"
        + (f"Found but not expressible as a law effect:\n\n{not_writable}\n\n"
           if not_writable else "")
        + "This is an ordinary drillid effect: edit it freely (the defaults are the values\n"
        f"found, the bounds {BOUND_FACTOR:g} times their size). Score it like a library effect:\n\n"
        f"    drillid diagnose DATA --law paper --effect-file THIS_FILE --effects {name} "
        "--json OUT\n"
        '"""\n')
    imports = ["from __future__ import annotations", "", "from typing import Any, ClassVar", "",
               "import casadi as ca"]
    if guesses:
        imports += ["import numpy as np"]
    imports += [""]
    if guesses:
        imports += ["from drillid.model.effects._data import centre_and_half_span, column_of"]
    imports += ["from drillid.model.effects.base import Effect, parameter, register_effect",
                "from drillid.parameters import ParameterSet"]
    class_lines = [
        "",
        f"FOUND_BY = {found_by!r}",
        "",
        "",
        "@register_effect",
        f"class {_class_name(name)}(Effect):",
        f'    """{summary[0].upper() + summary[1:]} (found by drillid diagnose --discover)."""',
        "",
        f"    name = {name!r}",
        f"    prefix = {name + '_'!r}",
        "    discovered = True",
        f"    summary = {('found by drillid diagnose --discover: ' + summary)!r}",
        f"    requires = {tuple(requires)!r}",
        "    confounded_with = (",
        "        \"a form found in one record's residual: the law's own parameters may \"",
        "        \"take up part of it when refitted jointly, which the diagnosis's \"",
        "        \"identifiability check reports\"",
        "    )",
        "    parameters = ParameterSet.of([",
        *parameters,
        "    ])",
        f"    fixed: ClassVar[tuple[str, ...]] = {fixed!r}",
    ]
    if by_hook["kinematics"]:
        class_lines.append('    acts_on = "measurement"')
        class_lines.append('    measurement_summary = "speed channel delayed"')
    source = docstring + "\n" + "\n".join(imports) + "\n" + "\n".join(class_lines) + "\n"
    for hook in hooks:
        source += "\n" + hook
    return source


def write_effect(form: DiscoveredForm, findings: Sequence[Finding], path: str | Path, *,
                 name: str = DEFAULT_EFFECT_NAME, command: str = "", record: str = "",
                 force: bool = False) -> Path:
    """Write the effect module to ``path`` (refused when it exists, unless ``force``).

    The source is compiled before it is written, so a file that is written also imports.

    Raises
    ------
    ConfigError
        For an existing file without ``force``, a name that is not an identifier or is a
        library effect's, or a form without terms.
    """
    from drillid import __version__
    from drillid.serialize import write_text_atomic

    path = Path(path)
    if path.exists() and not force:
        raise ConfigError(f"{path} exists; choose another file or give --force to replace it")
    if path.suffix != ".py":
        raise ConfigError(f"{path}: an effect module is a Python file; give a name ending in .py")
    source = effect_source(form, findings, name, command, record, __version__)
    compile(source, str(path), "exec")  # a bug of the writer must not reach the user's file
    write_text_atomic(path, source)
    return path
