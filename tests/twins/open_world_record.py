"""Make ``field_data/open_world_record.csv``: a record whose missing effect no library holds.

The record is made by the independent generator (:mod:`tests.twins.generator`), which shares no
code with drillid: the paper's field string and printed law at 12.6 rad/s, eta at the paper's
PSD, 60 N m of torque noise and 0.03 rad/s of speed noise, unsmoothed, 600 s at 50 Hz, and a
torque modulated once per bit revolution by :data:`AMPLITUDE` (a bit that bites harder on one
side: no effect of drillid's library depends on the bit's angle). The data card says so in
``[data.how_made]``, for people; an analysis reads its ``[columns]``.

Run from the repository root: ``python -m tests.twins.open_world_record`` (the shipped copy in
``drillid/resources/`` is the same file, copied).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from tests.twins.generator import PAPER_LAW, PAPER_PSD, TwinSpec, make_record, write_record

#: The hidden modulation: 1 + AMPLITUDE sin(angle + PHASE).
AMPLITUDE = 0.04
PHASE = 1.1
SPEC = TwinSpec(regime="paper", duration_s=600.0, sample_rate_hz=50.0, smoothing="none",
                torque_noise_Nm=60.0, speed_noise_rad_s=0.03, seed=2026)
COMMAND = "python -m tests.twins.open_world_record"


def revolution(state):
    """The once-per-revolution modulation of the torque (factor, added torque)."""
    return 1.0 + AMPLITUDE * math.sin(state["angle"] + PHASE), 0.0


def card(csv_name: str) -> str:
    """The data card (TOML) of the record."""
    import tomli_w

    psd = ", ".join(f"{k}={v:g}" for k, v in PAPER_PSD.items())
    document = {
        "data": {
            "file": csv_name,
            "description": (
                "SYNTHETIC field-like downhole record: the paper's field string at 12.6 rad/s, "
                "600 s at 50 Hz, unsmoothed, with a hidden effect that no effect of drillid's "
                "library holds. Not a measurement."),
            "synthetic": True,
            "sample_rate_hz": SPEC.sample_rate_hz,
            "source": "tests/twins independent generator (numpy/scipy, written from the paper)",
            "how_made": {
                "generator": "tests.twins.generator.make_record",
                "command": COMMAND,
                "seed": SPEC.seed,
                "hidden_effect": (
                    f"torque modulated once per bit revolution: tob x (1 + {AMPLITUDE:g} "
                    f"sin(bit angle + {PHASE:g})), the bit angle the integrated bit speed from "
                    "the start of the simulation"),
                "eta_psd": f"Eq. (15) of the paper, {psd}",
                "omega_rad_s": SPEC.omega_rad_s,
                "duration_s": SPEC.duration_s,
                "warmup_s": SPEC.warmup_s,
                "smoothing": "none",
                "sensor_noise": (
                    f"white Gaussian: torque {SPEC.torque_noise_Nm:g} N m, bit speed "
                    f"{SPEC.speed_noise_rad_s:g} rad/s, top speed "
                    f"{SPEC.top_speed_noise_rad_s:g} rad/s, WOB {SPEC.wob_noise_N:g} N"),
                "string": ("the paper's field string (Table 1), 100 linear elements, 10 modes, "
                           "section 4.1 damping"),
                "true_values": dict(PAPER_LAW),
                # The same modulation as numbers, for the page that compares what was found.
                "hidden_modulation": {"relative_amplitude": AMPLITUDE, "phase_rad": PHASE},
            },
        },
        "columns": {key: {"name": name, "unit": unit} for key, name, unit in (
            ("time", "time_s", "s"), ("bit_speed", "bit_speed_rad_s", "rad/s"),
            ("torque_on_bit", "torque_on_bit_Nm", "N m"),
            ("top_speed", "top_speed_rad_s", "rad/s"), ("wob", "wob_N", "N"),
            ("depth", "depth_m", "m"))},
    }
    header = ("# Data card of a SYNTHETIC record made by the independent twin generator of\n"
              "# drillid's tests (tests/twins), which shares no code with drillid.\n"
              "# [data.how_made] says how it was made, including the hidden effect: it is for\n"
              "# people, analyses read [columns].\n")
    return header + tomli_w.dumps(document)


def main(out: Path = Path("field_data/open_world_record.csv")) -> None:  # pragma: no cover
    frame, _ = make_record(replace(SPEC, torque_modifier=revolution))
    write_record(frame, out)
    out.with_suffix(".toml").write_text(card(out.name))


if __name__ == "__main__":  # pragma: no cover
    main()
