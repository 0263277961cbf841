"""The demo defines gamma and the regime, confirms the hidden effect from the record's data
card after the diagnosis, and draws bit_speed.png readably (issue 27)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.collections
import matplotlib.figure
import pytest

from drillid.cli.common import DEFAULT_PARAMS, DEFAULT_STRING
from drillid.cli.demo import confirm_hidden, explain_response
from drillid.cli.simulate import run_model
from drillid.data.columns import read_data_card
from drillid.plots.response import CLOSE_UP_CYCLES, response_figures
from drillid.serialize import read_toml

CARD = Path(__file__).resolve().parents[2] / "field_data" / "synthetic_field_record.toml"


def _summary(regime: int | None) -> dict:
    return {"speed_min_rad_s": 0.913, "speed_max_rad_s": 26.287, "omega_rad_s": 12.6,
            "gamma_ss": 1.0069, "steady_window_s": [1000.0, 2000.0], "regime": regime,
            "period_s": 9.059 if regime else None}


def test_gamma_is_defined_with_the_run_s_numbers() -> None:
    gamma, regime = explain_response(_summary(1))
    assert "gamma, the stick-slip severity: (w_max - w_min) / (2 Omega)" in gamma
    assert "(1000-2000 s) = (26.29 - 0.91) / (2 x 12.6) = 1.007" in gamma
    assert "above 0.5 the paper calls it severe" in gamma
    assert regime == ("regime 1: periodic: every cycle of the oscillation (period 9.06 s) is "
                      "the same")


@pytest.mark.parametrize(("regime", "words"), [
    (0, "regime 0: no oscillation"),
    (None, "regime None: aperiodic"),
    (2, "regime 2: periodic over 2 cycles"),
])
def test_every_regime_is_explained(regime: int | None, words: str) -> None:
    assert explain_response(_summary(regime))[1].startswith(words)


def test_the_card_records_what_was_hidden() -> None:
    hidden = read_toml(CARD, "data card")["data"]["how_made"]["hidden_effect"]
    card = read_data_card(CARD)
    assert card.hidden_effect == hidden == "stiction"
    assert card.metadata()["hidden_effect"] == hidden


def test_the_hidden_effect_is_confirmed_from_the_card(tmp_path: Path) -> None:
    metadata = read_data_card(CARD).metadata()
    found, hidden = confirm_hidden(metadata, "stiction")
    assert hidden == "stiction"
    assert found.endswith("hidden_effect = 'stiction': the diagnosis found the hidden effect, "
                          "stiction")
    missed, _ = confirm_hidden(metadata, "viscous")
    assert "did not find it (verdict: viscous)" in missed
    unknown, nothing = confirm_hidden(None, "stiction")
    assert nothing is None and "does not say" in unknown
    measured = tmp_path / "measured.toml"
    measured.write_text('[data]\nfile = "r.csv"\nsynthetic = false\n')
    assert confirm_hidden(read_data_card(measured).metadata(), None)[1] is None


def test_bit_speed_shows_the_last_cycles_and_an_envelope(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    saved: dict[str, matplotlib.figure.Figure] = {}
    original = matplotlib.figure.Figure.savefig

    def keep(figure, path, *args, **kwargs):
        saved[Path(path).name] = figure
        return original(figure, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    _, result, metrics = run_model(DEFAULT_STRING, DEFAULT_PARAMS, 12.6, 300.0, "exponential",
                                   None)
    response_figures(result, metrics, tmp_path)
    whole, close = saved["bit_speed.png"].axes
    period = metrics.period_s
    assert period and 5 < period < 15
    start, end = close.get_xlim()
    assert end == pytest.approx(metrics.window_end_s)
    assert end - start == pytest.approx(CLOSE_UP_CYCLES * period)
    low, high = whole.get_xlim()
    assert low <= 0.0 + 20 and high >= 300.0 - 20, "the whole run is shown"
    assert any(isinstance(c, matplotlib.collections.PolyCollection) for c in whole.collections)
    assert not whole.lines or all(len(line.get_xdata()) <= 2 for line in whole.lines), \
        "the whole run is an envelope, not every sample"
