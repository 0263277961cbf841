"""docs/effects.md lists every effect's parameters exactly as the code declares them."""

from __future__ import annotations

import math
import re
from pathlib import Path

from drillid.model.effects import available_effects, get_effect

DOC = Path(__file__).resolve().parents[2] / "docs" / "effects.md"


def _number(text: str) -> float:
    text = text.strip()
    return {"inf": math.inf, "-inf": -math.inf}.get(text, None) or float(text)


def documented_rows() -> dict[str, tuple[str, float, float, float]]:
    rows = {}
    for line in DOC.read_text().splitlines():
        match = re.match(r"\| `(\w+)` \| ([^|]+) \| ([^|]+) \| ([\[(])([^,]+), ([^\])]+)[\])] \|",
                         line)
        if match:
            name, unit, default, _, low, high = match.groups()
            rows[name] = (unit.strip(), _number(default), _number(low), _number(high))
    return rows


def test_every_parameter_is_documented_with_its_unit_default_and_bounds():
    rows = documented_rows()
    declared = {}
    for name in available_effects():
        effect = get_effect(name)
        if not type(effect).__module__.startswith("drillid.model.effects."):
            continue  # registered by a test or a user plugin, not part of the library
        for parameter in effect.prefixed_parameters():
            declared[parameter.name] = parameter
    missing = sorted(set(declared) - set(rows))
    assert not missing, f"undocumented parameters in docs/effects.md: {missing}"
    for name, parameter in declared.items():
        unit, default, low, high = rows[name]
        assert unit == parameter.unit, name
        assert math.isclose(default, parameter.default, rel_tol=1e-9), name
        assert low == parameter.lower or math.isclose(low, parameter.lower, rel_tol=1e-9), name
        assert high == parameter.upper or math.isclose(high, parameter.upper, rel_tol=1e-9), name
