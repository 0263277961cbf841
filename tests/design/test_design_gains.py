"""Robust design over the top drive's gains: the surrogate optimum, the CLI's variables."""

from __future__ import annotations

import math

import pytest
from click.testing import CliRunner

from drillid.cli.main import cli
from drillid.design.design_vector import DesignVariable, DesignVectorStudy
from drillid.errors import DesignError
from tests.design.test_robust_speed import KnownRiskSampler


class GainSampler(KnownRiskSampler):
    """A known exceedance probability of (Omega, gain), with common random numbers."""

    def gammas(self, omega, n, changes=None, drive=None):
        gain = (drive or {})["kp_N_m_s_rad"]
        self.computed += n
        return (self.uniform[:n] < self.probability(omega, gain)).astype(float)


def test_a_gain_among_the_design_variables_is_set_where_it_buys_the_lowest_speed():
    # P falls with the speed and with the gain: P = 0.05 on the line Omega = 10 - 3 (g - 1),
    # g in [0.5, 2], so the lowest safe speed, 7 rad/s, needs the largest gain.
    def probability(omega, gain):
        logit = -(omega - 10) - 3 * (gain - 1) + math.log(0.05 / 0.95)
        return 1 / (1 + math.exp(-logit))

    study = DesignVectorStudy(
        variables=(DesignVariable("omega", 4.0, 12.0, 7),
                   DesignVariable("kp_N_m_s_rad", 0.5, 2.0, 5)),
        gamma_max=10.0, samples=200, verify_samples=200, ridge=1e-3)
    study.fit(GainSampler(probability))
    assert study.status_ == "optimal"
    omega, gain = study.x_
    assert gain == pytest.approx(2.0)  # the largest gain buys the lowest speed
    assert omega == pytest.approx(10 - 3 * (2.0 - 1), abs=0.6)
    assert any(name.startswith("risk") for name in study.active_constraints_)
    assert "kp_N_m_s_rad at its upper bound 2" in study.active_constraints_
    assert study.to_dict()["design"] == {"omega": omega, "kp_N_m_s_rad": gain}
    assert study.verification_["samples"] == 200


@pytest.mark.parametrize(("variables", "objective", "message"), [
    ((DesignVariable("kp_N_m_s_rad", 1, 2), DesignVariable("omega", 4, 9)), "min-omega",
     "first design variable must be omega"),
    ((DesignVariable("omega", 4, 9), DesignVariable("kp_N_m_s_rad", -1, 2)), "min-omega",
     "cannot be negative"),
    ((DesignVariable("omega", 4, 9), DesignVariable("kp_N_m_s_rad", 1, 2, 2)), "min-omega",
     "at least 3 grid levels"),
    ((DesignVariable("omega", 4, 9), DesignVariable("kp_N_m_s_rad", 1, 2)), "max-rop",
     "include wob_scale"),
])
def test_bad_design_variables_are_refused(variables, objective, message):
    study = DesignVectorStudy(variables=variables, objective=objective)
    with pytest.raises(DesignError, match=message):
        study.fit(GainSampler(lambda omega, gain: 0.5))


@pytest.mark.parametrize(("arguments", "message"), [
    (["--top-drive", "pi", "--vars", "omega,kp_N_m_s_rad"],
     "needs its bounds: --bounds kp_N_m_s_rad=LOW:HIGH"),
    (["--top-drive", "pi", "--vars", "omega,kp"], "parameter of the pi top drive"),
    (["--vars", "omega,kp_N_m_s_rad", "--bounds", "kp_N_m_s_rad=1:2"],
     "give one with --top-drive"),
    (["--top-drive", "pi", "--vars", "omega,kp_N_m_s_rad", "--bounds", "kp_N_m_s_rad=1:2",
      "--grid", "4x4x4"], "one level count per variable of --vars"),
])
def test_robust_design_cli_names_what_is_wrong_with_its_variables(arguments, message):
    result = CliRunner().invoke(cli, ["robust-design", "--workers", "1", *arguments])
    assert result.exit_code != 0
    assert message in result.output
