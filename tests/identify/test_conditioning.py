"""The fit's coordinates, bounds and named combinations (issue: trustworthy identification)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drillid.identify.policy import (
    bound_side,
    determined_combinations,
    held_fixed,
    project,
)
from drillid.identify.problem import LawProblem, LawSamples
from drillid.model.law import BitRockLaw
from drillid.synth import law_record

PAPER = BitRockLaw.named("paper")
TRUTH = PAPER.parameters.defaults()


def _samples(law: BitRockLaw, values: dict[str, float], duration: float = 120.0) -> LawSamples:
    frame = law_record(law, values, duration=duration, seed=4, speed_noise_rad_s=0.0,
                       smoothing_samples=1)
    speed = frame.attrs["true_speed"]
    keep = speed > 1.0
    return LawSamples(speed[keep], frame.attrs["true_acceleration"][keep],
                      frame["time_s"].to_numpy()[keep],
                      frame["torque_on_bit_Nm"].to_numpy()[keep])


def _condition(problem: LawProblem, values: dict[str, float]) -> float:
    jacobian = problem.jacobian(problem.z_of(values))
    return float(np.linalg.cond(jacobian.T @ jacobian))


def test_amplitude_coordinates_remove_the_b0_b2_degeneracy() -> None:
    # The degenerate corner the issue measured on a base-law fit: a small b0 and a large b2
    # (b0 = -15, b2 = 963), i.e. a torque carried almost entirely by the speed term.
    values = {**TRUTH, "b0": -15.0, "b2": 963.0}
    samples = _samples(PAPER, values)
    fixed = {"b1": TRUTH["b1"]}
    paper = LawProblem(PAPER, samples, fixed, scale_values=values, parameterisation="paper")
    amplitudes = LawProblem(PAPER, samples, fixed, scale_values=values)
    assert amplitudes.fit_names[:2] == ["coulomb_Nm", "speed_Nm"]
    assert paper.fit_names[:2] == ["b0", "b2"]
    raw, better = _condition(paper, values), _condition(amplitudes, values)
    # Independent check of the degeneracy in the paper's coordinates: the columns of b0 and
    # b2 are nearly parallel (their cosine), in the amplitudes they are not.
    jp = paper.jacobian(paper.z_of(values))
    ja = amplitudes.jacobian(amplitudes.z_of(values))

    def cosine(j):
        return abs(j[:, 0] @ j[:, 1]) / (np.linalg.norm(j[:, 0]) * np.linalg.norm(j[:, 1]))

    assert cosine(jp) > 0.9999
    assert cosine(ja) < 0.99
    assert better < raw / 100.0, (raw, better)
    # Both coordinates describe the same law: same torque at the same point.
    assert np.allclose(paper.model(paper.z_of(values)),
                       amplitudes.model(amplitudes.z_of(values)), rtol=1e-10)


def test_amplitude_coordinates_round_trip_and_carry_the_covariance() -> None:
    samples = _samples(PAPER, TRUTH, duration=60.0)
    problem = LawProblem(PAPER, samples, {"b1": TRUTH["b1"]}, scale_values=TRUTH)
    z = problem.z_of(TRUTH)
    back = problem.values_of(z)
    for name, value in TRUTH.items():
        assert back[name] == pytest.approx(value, rel=1e-12), name
    # d p / d u against central differences of the mapping (an independent derivative).
    gradient = problem.parameter_jacobian(z)
    step = 1e-6
    for j in range(len(z)):
        shift = np.zeros_like(z)
        shift[j] = step
        numeric = (problem.physical(z + shift) - problem.physical(z - shift)) / (
            2 * step * problem.scales[j])
        assert np.allclose(gradient[:, j], numeric, rtol=1e-5, atol=1e-9), problem.fit_names[j]


def test_ipopt_answers_a_hair_outside_are_projected_onto_the_bounds() -> None:
    samples = _samples(PAPER, TRUTH, duration=60.0)
    problem = LawProblem(PAPER, samples, {"b1": TRUTH["b1"]}, scale_values=TRUTH)
    z = problem.z_of({**TRUTH, "b4": 1e-3})
    j = problem.free_names.index("b4")
    z[j] = 0.9999951876120921e-3 / problem.scales[j]  # the value that crashed calibrate
    values = problem.values_of(z)
    assert values["b4"] == PAPER.parameters["b4"].lower
    assert bound_side(values["b4"], 1e-3, 5.0) == "lower"
    assert bound_side(0.0011, 1e-3, 5.0) is None
    assert bound_side(1e-13, 0.0, 1.0, scale=1.0) == "lower"
    assert project({"b4": 2.0, "b5": 2.0005}, PAPER)["b5"] - project(
        {"b4": 2.0, "b5": 2.0005}, PAPER)["b4"] >= 1e-3 - 1e-15


def test_determined_combinations_name_products_ratios_and_singles() -> None:
    rng = np.random.default_rng(0)
    names = ["beta1", "beta2", "b3"]
    values = {"beta1": 0.2, "beta2": 2.0, "b3": 0.4}
    # Log-parameter covariance: (1, -1) on beta1, beta2 is free (only the product is
    # determined), everything else tight.
    direction = np.array([1.0, -1.0, 0.0]) / math.sqrt(2)
    log_cov = 4.0 * np.outer(direction, direction) + 1e-4 * np.eye(3)
    d = np.array([values[n] for n in names])
    found = determined_combinations(log_cov * np.outer(d, d), names, values)
    assert len(found) == 1 and found[0]["kind"] == "product"
    assert "only beta1 beta2 is determined" in found[0]["text"]
    direction = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    log_cov = 4.0 * np.outer(direction, direction) + 1e-4 * np.eye(3)
    assert determined_combinations(log_cov * np.outer(d, d), names, values)[0]["kind"] == "ratio"
    log_cov = np.diag([1e-4, 1e-4, 9.0])
    single = determined_combinations(log_cov * np.outer(d, d), names, values)
    assert single[0]["kind"] == "single" and single[0]["parameters"] == ["b3"]
    # Both combinations of one pair undetermined: neither parameter is, one entry says so.
    log_cov = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 1e-4]])
    both = determined_combinations(log_cov * np.outer(d, d), names, values)
    assert [entry["kind"] for entry in both] == ["neither"]
    assert "neither beta1 nor beta2" in both[0]["text"] or "neither beta2 nor beta1" in both[0][
        "text"]
    tight = np.diag(rng.uniform(1e-5, 1e-4, 3)) * np.outer(d, d)
    assert determined_combinations(tight, names, values) == []


def test_every_fit_holds_the_effects_constants() -> None:
    law = BitRockLaw.named("paper", ["wob_coupling", "rock_drift"])
    frame = law_record(PAPER, TRUTH, duration=60.0, seed=1)
    frame["wob_N"] = 1.0e5 + 1.0e3 * np.sin(frame["time_s"].to_numpy())
    fixed = held_fixed(law, frame)
    constants = [name for effect in law.effects for name in effect.fixed_prefixed()]
    assert constants and set(constants) <= set(fixed)
    assert fixed["wob_reference_N"] == pytest.approx(np.median(frame["wob_N"]),
                                                                  rel=1e-2)
    assert fixed["b1"] == TRUTH["b1"]
    # A user's value of a constant replaces the guess; it is still held.
    assert held_fixed(law, frame, {"wob_reference_N": 9e4})[
        "wob_reference_N"] == 9e4
    assert "b1" not in held_fixed(law, frame, {})
