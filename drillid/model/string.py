"""Drill-string description, finite-element assembly and modal reduction.

The string is a sequence of sections (drill pipe, BHA, ...) described in a TOML file such as
``calibration/field_string.toml`` (Table 1 of the paper). It is meshed with two-node linear
torsional elements, Eq. (1) and (5) of the paper, in the frame rotating with the top drive, Eq.
(4): the top node is clamped, so the free degrees of freedom are nodes 1..n, the bit being node n.
The m lowest elastic modes of Eq. (7), normalised to unit modal mass, give the reduced model of
Eq. (8)-(10) with diagonal modal damping.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.linalg

from drillid.data.units import file_number
from drillid.errors import ConfigError
from drillid.model.drives import TopDriveSpec
from drillid.serialize import read_toml

#: Unit of each numeric key of a ``[[sections]]`` table, for messages about wrong values.
SECTION_UNITS = {
    "length_m": "m",
    "inner_radius_m": "m",
    "outer_radius_m": "m",
    "youngs_modulus_Pa": "Pa",
    "poisson_ratio": "1",
    "density_kg_m3": "kg/m^3",
}


@dataclass(frozen=True)
class Section:
    """A uniform tubular section of the string (one row of the paper's Table 1).

    Parameters
    ----------
    name
        Label, for instance ``"drill pipe"``.
    length_m
        Section length [m].
    inner_radius_m, outer_radius_m
        Radii of the tube [m]; ``inner_radius_m`` may be 0 for a solid bar.
    youngs_modulus_Pa
        Young's modulus E [Pa].
    poisson_ratio
        Poisson's coefficient nu [-]; the shear modulus is G = E / (2 (1 + nu)).
    density_kg_m3
        Volumetric mass density rho [kg/m^3].
    elements
        Number of finite elements in this section; ``None`` lets the mesh distribute the
        string's total element count by length.
    """

    name: str
    length_m: float
    inner_radius_m: float
    outer_radius_m: float
    youngs_modulus_Pa: float
    poisson_ratio: float
    density_kg_m3: float
    elements: int | None = None

    def __post_init__(self) -> None:
        label = f"section {self.name!r}"
        for attribute in ("length_m", "outer_radius_m", "youngs_modulus_Pa", "density_kg_m3"):
            value = getattr(self, attribute)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{label}: {attribute} must be a positive number, got {value!r}")
        if not (math.isfinite(self.inner_radius_m) and self.inner_radius_m >= 0):
            raise ConfigError(f"{label}: inner_radius_m must be >= 0, got {self.inner_radius_m!r}")
        if self.inner_radius_m >= self.outer_radius_m:
            raise ConfigError(
                f"{label}: inner radius {self.inner_radius_m} m must be smaller than the outer "
                f"radius {self.outer_radius_m} m (radii, not diameters, in metres)"
            )
        if not (-1.0 < self.poisson_ratio < 0.5):
            raise ConfigError(
                f"{label}: poisson_ratio must lie in (-1, 0.5), got {self.poisson_ratio}"
            )
        if self.elements is not None and (not isinstance(self.elements, int) or self.elements < 1):
            raise ConfigError(
                f"{label}: elements must be a positive integer, got {self.elements!r}"
            )

    @property
    def shear_modulus_Pa(self) -> float:
        return self.youngs_modulus_Pa / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def polar_moment_m4(self) -> float:
        """Polar area moment of inertia J = pi/2 (r_o^4 - r_i^4)."""
        return 0.5 * math.pi * (self.outer_radius_m**4 - self.inner_radius_m**4)

    @property
    def wave_speed_m_s(self) -> float:
        return math.sqrt(self.shear_modulus_Pa / self.density_kg_m3)


@dataclass(frozen=True)
class StringDescription:
    """A drill string: sections from top to bit, mesh, modal truncation and damping.

    Parameters
    ----------
    sections
        Sections from the top drive down to the bit.
    elements
        Total number of linear finite elements (the paper uses 100).
    modes
        Number m of elastic modes kept in the reduced model.
    damping_ratios
        Modal damping ratios of the first modes, in order.
    damping_ratio_rest
        Damping ratio of every mode beyond ``damping_ratios``.
    bit_inertia_kg_m2
        Optional lumped rotary inertia added at the bit node.
    top_drive
        The top drive (``[top_drive]`` table; default ``constant``, the paper's clamped top):
        see :mod:`drillid.model.drives`.
    name
        Label used in reports.
    """

    sections: tuple[Section, ...]
    elements: int = 100
    modes: int = 10
    damping_ratios: tuple[float, ...] = (0.005, 0.03, 0.03)
    damping_ratio_rest: float = 0.005
    bit_inertia_kg_m2: float = 0.0
    top_drive: TopDriveSpec = TopDriveSpec()
    name: str = "string"
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not self.sections:
            raise ConfigError("a string needs at least one section")
        if not isinstance(self.elements, int) or self.elements < 1:
            raise ConfigError(f"elements must be a positive integer, got {self.elements!r}")
        if not isinstance(self.modes, int) or self.modes < 1:
            raise ConfigError(f"modes must be a positive integer, got {self.modes!r}")
        explicit = [s.elements for s in self.sections if s.elements is not None]
        if len(explicit) == len(self.sections) and sum(explicit) != self.elements:
            raise ConfigError(
                f"the sections' element counts add up to {sum(explicit)} but the mesh asks for "
                f"{self.elements} elements; make them agree or drop one of them"
            )
        if self.elements < len(self.sections):
            raise ConfigError(
                f"{self.elements} elements cannot mesh {len(self.sections)} sections; "
                "use at least one element per section"
            )
        if self.modes > self.elements:
            raise ConfigError(
                f"modes = {self.modes} exceeds the {self.elements} degrees of freedom of the mesh "
                f"({self.elements} elements, top node clamped); use modes <= {self.elements} or a "
                "finer mesh"
            )
        for ratio in (*self.damping_ratios, self.damping_ratio_rest):
            if not (0.0 <= ratio < 1.0):
                raise ConfigError(f"damping ratios must lie in [0, 1), got {ratio}")
        if not (math.isfinite(self.bit_inertia_kg_m2) and self.bit_inertia_kg_m2 >= 0):
            raise ConfigError(f"bit_inertia_kg_m2 must be >= 0, got {self.bit_inertia_kg_m2}")

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_toml(cls, path: str | Path) -> StringDescription:
        """Read a string description file (see ``calibration/field_string.toml``)."""
        path = Path(path)
        document = read_toml(path, "string description file")
        return cls.from_dict(document, source=str(path))

    @classmethod
    def from_dict(cls, document: dict, source: str = "") -> StringDescription:
        """Build the description from the tables of a string description file.

        Raises
        ------
        ConfigError
            Naming the file (``source``), the table and key, the value found and what was
            expected, for unknown or missing keys, values that are not numbers (or not whole
            numbers where a count is expected) and values out of range.
        """
        where = source or "string description"
        known_top = {"name", "sections", "mesh", "modes", "bit", "top_drive"}
        unknown = sorted(set(document) - known_top)
        if unknown:
            raise ConfigError(f"{where}: unknown table(s) {unknown}; known: {sorted(known_top)}")
        raw_sections = document.get("sections")
        if not raw_sections or not isinstance(raw_sections, list):
            raise ConfigError(f"{where}: needs at least one [[sections]] table")
        section_keys = set(Section.__dataclass_fields__)
        sections = []
        for index, raw in enumerate(raw_sections):
            if not isinstance(raw, dict):
                raise ConfigError(f"{where}: [[sections]] entry {index} must be a table")
            unknown = sorted(set(raw) - section_keys)
            missing = sorted(section_keys - set(raw) - {"elements", "name"})
            if unknown:
                raise ConfigError(f"{where}: section {index}: unknown key(s) {unknown}")
            if missing:
                raise ConfigError(f"{where}: section {index}: missing key(s) {missing}")
            raw = {"name": f"section {index}", **raw}
            label = f"{where}: [[sections]] entry {index} ({raw['name']!r})"
            for key, unit in SECTION_UNITS.items():
                raw[key] = file_number(raw[key], f"{label} {key}", unit)
            if raw.get("elements") is not None:
                raw["elements"] = file_number(raw["elements"], f"{label} elements", integer=True)
            try:
                sections.append(Section(**raw))
            except ConfigError as error:
                raise ConfigError(f"{where}: {error}") from error
        mesh = _table(document, "mesh", where)
        modes = _table(document, "modes", where)
        bit = _table(document, "bit", where)
        for name, table, allowed in (
            ("mesh", mesh, {"elements"}),
            ("modes", modes, {"count", "damping_ratios", "damping_ratio_rest"}),
            ("bit", bit, {"inertia_kg_m2"}),
        ):
            unknown = sorted(set(table) - allowed)
            if unknown:
                raise ConfigError(
                    f"{where}: [{name}]: unknown key(s) {unknown}; allowed: {sorted(allowed)}"
                )
        default_elements = sum(s.elements for s in sections if s.elements) or 100
        ratios = modes.get("damping_ratios", [0.005, 0.03, 0.03])
        if not isinstance(ratios, list):
            raise ConfigError(
                f"{where}: [modes] damping_ratios = {ratios!r}; expected an array of "
                "dimensionless numbers, one per mode from the first, such as [0.005, 0.03]"
            )
        options = {
            "elements": file_number(
                mesh.get("elements", default_elements), f"{where}: [mesh] elements", integer=True
            ),
            "modes": file_number(modes.get("count", 10), f"{where}: [modes] count", integer=True),
            "damping_ratios": tuple(
                file_number(ratio, f"{where}: [modes] damping_ratios[{index}]", "1")
                for index, ratio in enumerate(ratios)
            ),
            "damping_ratio_rest": file_number(
                modes.get("damping_ratio_rest", 0.005), f"{where}: [modes] damping_ratio_rest", "1"
            ),
            "bit_inertia_kg_m2": file_number(
                bit.get("inertia_kg_m2", 0.0), f"{where}: [bit] inertia_kg_m2", "kg m^2"
            ),
        }
        drive_table = _table(document, "top_drive", where)
        if drive_table:
            options["top_drive"] = TopDriveSpec.from_table(drive_table, where)
        try:
            return cls(
                sections=tuple(sections),
                name=str(document.get("name", "string")),
                source=source,
                **options,
            )
        except ConfigError as error:
            raise ConfigError(f"{where}: {error}") from error

    def with_options(self, **changes) -> StringDescription:
        """Copy with some fields changed (for instance ``modes=20`` or ``elements=200``)."""
        values = {f: getattr(self, f) for f in self.__dataclass_fields__}
        if "elements" in changes and "sections" not in changes:
            # A new total count is redistributed by length.
            values["sections"] = tuple(
                Section(**{**asdict(s), "elements": None}) for s in self.sections
            )
        values.update(changes)
        return StringDescription(**values)

    # ----------------------------------------------------------------- mesh
    @property
    def length_m(self) -> float:
        return sum(s.length_m for s in self.sections)

    def element_counts(self) -> list[int]:
        """Elements per section: explicit counts, the rest shared by length (largest remainder)."""
        counts = [s.elements for s in self.sections]
        free = [i for i, c in enumerate(counts) if c is None]
        remaining = self.elements - sum(c for c in counts if c is not None)
        if free:
            if remaining < len(free):
                raise ConfigError(
                    f"only {remaining} elements left for {len(free)} sections without an explicit "
                    "count; raise the total element count"
                )
            lengths = np.array([self.sections[i].length_m for i in free])
            share = remaining * lengths / lengths.sum()
            base = np.maximum(np.floor(share).astype(int), 1)
            while base.sum() > remaining:
                base[np.argmax(base)] -= 1
            order = np.argsort(-(share - np.floor(share)))
            k = 0
            while base.sum() < remaining:
                base[order[k % len(order)]] += 1
                k += 1
            for i, c in zip(free, base, strict=True):
                counts[i] = int(c)
        return [int(c) for c in counts]

    def node_positions_m(self) -> np.ndarray:
        """Depth of every node, top (0 m) to bit."""
        positions = [0.0]
        for section, count in zip(self.sections, self.element_counts(), strict=True):
            h = section.length_m / count
            positions.extend(positions[-1] + h * np.arange(1, count + 1))
        return np.asarray(positions)

    def assemble(self) -> tuple[np.ndarray, np.ndarray]:
        """Full mass and stiffness matrices (all n + 1 nodes, top node included).

        Linear two-node element of length h: stiffness G J / h [[1, -1], [-1, 1]], consistent
        mass rho J h / 6 [[2, 1], [1, 2]].
        """
        counts = self.element_counts()
        n_nodes = sum(counts) + 1
        mass = np.zeros((n_nodes, n_nodes))
        stiffness = np.zeros((n_nodes, n_nodes))
        node = 0
        local_k = np.array([[1.0, -1.0], [-1.0, 1.0]])
        local_m = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6.0
        for section, count in zip(self.sections, counts, strict=True):
            h = section.length_m / count
            gj_over_h = section.shear_modulus_Pa * section.polar_moment_m4 / h
            rho_j_h = section.density_kg_m3 * section.polar_moment_m4 * h
            for _ in range(count):
                index = np.ix_([node, node + 1], [node, node + 1])
                stiffness[index] += gj_over_h * local_k
                mass[index] += rho_j_h * local_m
                node += 1
        mass[-1, -1] += self.bit_inertia_kg_m2
        return mass, stiffness

    def damping_ratio(self, mode_index: int) -> float:
        if mode_index < len(self.damping_ratios):
            return self.damping_ratios[mode_index]
        return self.damping_ratio_rest

    def structure_key(self) -> str:
        """A short hash of everything that defines the reduced model."""
        document = {
            "sections": [asdict(s) for s in self.sections],
            "elements": self.element_counts(),
            "modes": self.modes,
            "damping": [self.damping_ratio(i) for i in range(self.modes)],
            "bit_inertia": self.bit_inertia_kg_m2,
        }
        # Only a drive enters the key, so the clamped string's keys (sweep folders, step
        # checks) stay those they were before drives existed.
        if not self.top_drive.clamped:
            document["top_drive"] = [self.top_drive.name, [list(v) for v in self.top_drive.given]]
        payload = json.dumps(document, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    @cached_property
    def reduced(self) -> ReducedModel:
        return ReducedModel.from_string(self)

    def with_top_drive(self, name: str, **values: float) -> StringDescription:
        """Copy driven by the drive ``name`` with the given parameter values (the rest derived
        from the string); values of the same drive already set are kept unless given again."""
        given = dict(self.top_drive.given) if name == self.top_drive.name else {}
        spec = TopDriveSpec(name, tuple(sorted({**given, **values}.items())))
        return self.with_options(top_drive=spec)


@dataclass(frozen=True)
class ReducedModel:
    """The m-mode reduced model of Eq. (9)-(10), modes normalised to unit modal mass.

    In modal coordinates q (u = Phi q) every mode obeys
    ``q_i'' + 2 zeta_i omega_i q_i' + omega_i^2 q_i = phi_i T_bit + r_i dOmega/dt``,
    where ``phi_i`` is mode i at the bit and ``r_i`` couples an accelerating top drive into the
    rotating frame (zero for a constant top speed, the paper's case).

    Attributes
    ----------
    omega_rad_s
        Natural angular frequencies of the kept modes [rad/s].
    damping
        Their damping ratios.
    bit_shape
        Mode shapes at the bit node, ``Phi[bit, :]``.
    initial_velocity_per_omega
        ``-Mtilde^-1 Phi^T M 1``: modal velocities at t = 0 per unit top speed, Eq. (10).
    drive_coupling
        ``r``: minus the modal projection of the inertia of the whole string, including the top
        node's coupling, per unit top-drive acceleration.
    all_frequencies_hz
        Every natural frequency of the clamped-free mesh [Hz].
    shapes
        Mode shapes at every free node, shape (n, m).
    positions_m
        Depth of the free nodes (the bit last).
    top_shape
        Mode shapes at the first node below the top, ``Phi[0, :]``: the twist of the first
        element is ``top_shape @ q``.
    top_element_stiffness_N_m_rad
        Stiffness G J / h of the first element, whose torque is
        ``-top_element_stiffness * (top_shape @ q)`` (converges slowly with the number of
        modes: 2 % low in steady rotation with 10; the torque at the top is better had from the
        string's momentum balance, see :meth:`drillid.simulate.schemes.Scheme.observer`).
    string_inertia_kg_m2
        Rotary inertia of the whole string, ``1^T M 1`` (top node and bit inertia included).
    """

    omega_rad_s: np.ndarray
    damping: np.ndarray
    bit_shape: np.ndarray
    initial_velocity_per_omega: np.ndarray
    drive_coupling: np.ndarray
    all_frequencies_hz: np.ndarray
    shapes: np.ndarray
    positions_m: np.ndarray
    top_shape: np.ndarray
    top_element_stiffness_N_m_rad: float
    string_inertia_kg_m2: float

    @classmethod
    def from_string(cls, string: StringDescription) -> ReducedModel:
        mass, stiffness = string.assemble()
        # Rotating frame: the top node moves with the top drive, so it is clamped (Eq. 4-6).
        m_free, k_free = mass[1:, 1:], stiffness[1:, 1:]
        eigenvalues, vectors = scipy.linalg.eigh(k_free, m_free)
        if eigenvalues[0] <= 0:
            raise ConfigError("the stiffness matrix is singular; check the section properties")
        # eigh returns M-orthonormal vectors: Phi^T M Phi = I, so Mtilde = I.
        m = string.modes
        shapes = vectors[:, :m]
        # Fix the sign so that every mode is positive at the bit (reproducible reports).
        signs = np.where(shapes[-1, :] < 0, -1.0, 1.0)
        shapes = shapes * signs
        ones = np.ones(m_free.shape[0])
        inertia = m_free @ ones
        initial = -(shapes.T @ inertia)
        drive = -(shapes.T @ (inertia + mass[1:, 0]))
        return cls(
            omega_rad_s=np.sqrt(eigenvalues[:m]),
            damping=np.array([string.damping_ratio(i) for i in range(m)]),
            bit_shape=shapes[-1, :].copy(),
            initial_velocity_per_omega=initial,
            drive_coupling=drive,
            all_frequencies_hz=np.sqrt(eigenvalues) / (2 * math.pi),
            shapes=shapes,
            positions_m=string.node_positions_m()[1:],
            top_shape=shapes[0, :].copy(),
            top_element_stiffness_N_m_rad=float(-stiffness[0, 1]),
            string_inertia_kg_m2=float(np.sum(mass)),
        )

    @property
    def modes(self) -> int:
        return len(self.omega_rad_s)

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega_rad_s / (2 * math.pi)

    def initial_state(self, omega: float) -> np.ndarray:
        """State [q, q'] at t = 0 for a string at rest when the top drive starts at ``omega``."""
        return np.concatenate([np.zeros(self.modes), omega * self.initial_velocity_per_omega])


def _table(document: dict, name: str, where: str) -> dict:
    """The optional table ``[name]`` of a string description file (empty when absent)."""
    table = document.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: {name} = {table!r} must be a table, [{name}]")
    return table
