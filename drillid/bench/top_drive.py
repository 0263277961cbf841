"""Case DRIVE: the cost of a controlled top drive against the constant-speed top (issue 14).

Field string, m = 10 modes, the paper's law at 12.6 rad/s, 2000 s, one core. The clamped top
(the paper's) runs its diagonal modal step; a drive couples the modes through its controller,
so its step propagates the whole closed loop with a dense matrix exponential
(:class:`~drillid.simulate.schemes.DrivenExponentialScheme`). Measured in one run at the same
step (the clamped string's accuracy-chosen one), best of ``repeats`` with the runs
interleaved: the stiff PI drive (1000 Z, the same stick-slip as the clamped top, so the same
work in the torque loop), and the default softtorque and ztorque drives (which remove the
stick-slip, so their loop needs fewer evaluations). Target: at most 1.5x the clamped cost.
"""

from __future__ import annotations

from drillid.bench import judge_timing
from drillid.model.drives.system import string_properties
from drillid.model.params_io import ModelParameters
from drillid.model.string import StringDescription
from drillid.resources import FIELD_STRING, PAPER_PARAMETERS, resource_path
from drillid.simulate.convergence import choose_step
from drillid.simulate.runner import Simulator

OMEGA = 12.6
TARGET_RATIO = 1.5


def _drives(string: StringDescription) -> dict[str, StringDescription]:
    properties = string_properties(string)
    kp = 1000.0 * properties.impedance_N_m_s_rad
    return {
        "constant (clamped top)": string,
        "pi, stiff (kp = 1000 Z)": string.with_top_drive(
            "pi", kp_N_m_s_rad=kp, ki_N_m_rad=0.2 * properties.first_frequency_rad_s * kp),
        "softtorque (defaults)": string.with_top_drive("softtorque"),
        "ztorque (defaults)": string.with_top_drive("ztorque"),
    }


def run(quick: bool = False) -> dict:
    duration = 200.0 if quick else 2000.0
    repeats = 2 if quick else 5
    string = StringDescription.from_toml(resource_path(FIELD_STRING))
    parameters = ModelParameters.read(resource_path(PAPER_PARAMETERS))
    law, values = parameters.law, parameters.values
    dt = choose_step(string, law, values, [OMEGA]).dt_s
    simulators = {name: Simulator(driven, law, dt=dt) for name, driven in
                  _drives(string).items()}
    for simulator in simulators.values():
        simulator.run(OMEGA, 10.0, values)  # compile and warm up outside the timing
    best: dict[str, object] = {}
    for _ in range(repeats):
        for name, simulator in simulators.items():
            result = simulator.run(OMEGA, duration, values)
            if name not in best or result.wall_s < best[name].wall_s:
                best[name] = result
    scale = 2000.0 / duration
    clamped = best["constant (clamped top)"]
    drives = {}
    rows = []
    for name, result in best.items():
        metrics = result.metrics()
        ratio = result.wall_s / clamped.wall_s
        drives[name] = {"wall_s": result.wall_s, "wall_per_2000_s": result.wall_s * scale,
                        "ratio": ratio, "states": int(simulators[name].kernels.n_state),
                        "evaluations_per_step": result.stats["evaluations_per_step"],
                        "gamma": metrics.gamma}
        rows.append({"metric": f"{name}: wall per 2000 s (gamma {metrics.gamma:.3f}, "
                               f"{result.stats['evaluations_per_step']:.2f} evaluations/step)",
                     "value": result.wall_s * scale, "unit": "s", "target": "-", "ok": None})
        if result is not clamped:
            rows.append(judge_timing({"metric": f"{name}: cost / clamped top", "value": ratio,
                                      "unit": "x", "target": f"<= {TARGET_RATIO}",
                                      "ok": ratio <= TARGET_RATIO}, quick))
    return {
        "case": "DRIVE",
        "description": f"field string, 10 modes, paper law, {OMEGA} rad/s, {duration:g} s, "
                       f"dt = {dt * 1e3:g} ms for every drive",
        "dt_s": dt, "duration_s": duration, "drives": drives, "rows": rows,
    }
