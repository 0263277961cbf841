"""Probes of the diagnosis: a hidden library effect scored with the turning points judged or
left out (the numbers in :class:`drillid.diagnose.candidates.Diagnosis`'s ``mask_turning_points``)::

    python -m tests.diagnose.probes stiction
    python -m tests.diagnose.probes sensor_lag

(from the checkout's root; a script for people, not a test). The records are those of
``tests/diagnose/test_hidden_effects.py`` at 5 times the paper's eta.
"""

from __future__ import annotations

import argparse

from drillid import synth
from drillid.diagnose.candidates import Diagnosis
from drillid.model.string import StringDescription

#: The suite's stronger truths at 5x eta (tests/diagnose/test_hidden_effects.py, STRONGER).
STRONGER = {"sensor_lag": {"tau": 0.15}}


def main() -> None:  # pragma: no cover - a script for people
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("hidden")
    parser.add_argument("--eta-scale", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    string = StringDescription.from_toml(synth.FIELD_STRING)
    frame = synth.generate(hidden=args.hidden, eta_scale=args.eta_scale, duration=300.0,
                           seed=args.seed, hidden_values=STRONGER.get(args.hidden)).frame
    for mask in (True, False):
        diagnosis = Diagnosis("paper", string=string, mask_turning_points=mask).fit(frame)
        best = next(c for c in diagnosis.candidates_ if c["effect"] == args.hidden)
        print(f"turning points {'left out' if mask else 'judged'}: verdict "
              f"{diagnosis.verdict_}; {args.hidden} removes {100 * best['improvement']:.1f} % "
              f"of the CV MSE ({best['folds_improved']}/{len(best['fold_rmse_Nm'])} folds)")


if __name__ == "__main__":  # pragma: no cover
    main()
