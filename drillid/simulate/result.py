"""The output of one simulation: a uniform time grid of the bit's response and the inputs."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from drillid.simulate import metrics as response_metrics

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["OUTPUT_COLUMNS", "SimulationResult"]

#: Columns of :attr:`SimulationResult.data`, in the order the C driver writes them.
OUTPUT_COLUMNS = (
    "time_s", "bit_speed_rad_s", "bit_acceleration_rad_s2", "torque_on_bit_Nm", "eta",
    "top_speed_rad_s", "top_torque_Nm", "motor_torque_Nm",
)


@dataclass
class SimulationResult:
    """Output of one run on a uniform output grid.

    Attributes
    ----------
    data
        Array of shape (n_out, 8), columns :data:`OUTPUT_COLUMNS`; the torque on bit includes
        the fluctuation ``(1 + eta)`` and is the resisting torque (positive forwards). The top
        speed is the top's (the set speed for the clamped top), the top torque the torque in
        the string at the top (what a top-drive sensor reads), the motor torque what the drive
        applies to the top (with the clamped top, the torque that holds it at the set speed).
    omega
        Nominal top speed [rad/s] (the mean of the top speed when it is a time series).
    scheme, dt_s, wall_s, backend
        How the run was made and how long it took (``backend`` is ``"compiled"``: the C
        driver is the only integrator loop).
    stats
        Residual evaluations (total, largest per step), non-converged steps.
    """

    data: np.ndarray
    omega: float
    scheme: str
    dt_s: float
    wall_s: float
    backend: str
    stats: dict[str, float] = field(default_factory=dict)
    #: How the step was chosen, when by accuracy (``StepChoice.to_dict()``); else None.
    step_choice: dict | None = None
    #: The named initial state of the run (:mod:`drillid.simulate.start`); None when the
    #: caller gave the state vector itself.
    start: str | None = None
    #: Whether the deterministic model ends in different regimes from rest and from steady
    #: rotation with a kick (``Bistability.to_dict()``), when checked; else None.
    bistability: dict | None = None

    def column(self, name: str) -> np.ndarray:
        return self.data[:, OUTPUT_COLUMNS.index(name)]

    @property
    def time(self) -> np.ndarray:
        return self.column("time_s")

    @property
    def bit_speed(self) -> np.ndarray:
        return self.column("bit_speed_rad_s")

    @property
    def bit_acceleration(self) -> np.ndarray:
        return self.column("bit_acceleration_rad_s2")

    @property
    def torque_on_bit(self) -> np.ndarray:
        return self.column("torque_on_bit_Nm")

    @property
    def eta(self) -> np.ndarray:
        return self.column("eta")

    @property
    def top_speed(self) -> np.ndarray:
        return self.column("top_speed_rad_s")

    def frame(self) -> pd.DataFrame:
        import pandas as pd  # imported when used: 0.3 s of a short `drillid simulate`

        return pd.DataFrame(self.data, columns=list(OUTPUT_COLUMNS))

    def metrics(self, **options) -> response_metrics.ResponseMetrics:
        """Steady-state response metrics (see :func:`drillid.simulate.metrics.analyse`)."""
        return response_metrics.analyse(self.time, self.bit_speed, self.omega, **options)
