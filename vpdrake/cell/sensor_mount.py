"""The sensor assembly on the flange: the bracket's geometry and what the arm carries (mass, centre of mass).

Frames: F = `tool0` (the UR tool flange, z out of it), S = the sensor's optical frame; the
sensor description gives X_FS. The Drake cell draws the bracket from `bracket_box`, and the
program's `set_payload` comes from `load_payload`, so both describe the same bracket.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from vpdrake.cell.sensor import SensorSpec
from vpdrake.util.errors import VpdrakeError

# The bracket starts this far out of the flange face (m), so its box never touches wrist 3.
BRACKET_START_M = 0.01
# The box stops this short of the housing (m), so the two shapes of one body do not overlap.
BRACKET_GAP_M = 0.002


@dataclass(frozen=True)
class Payload:
    """The load on the flange: mass (kg) and centre of mass cog_F (3,) m in the flange frame tool0."""

    mass_kg: float
    cog_F: np.ndarray

    def to_dict(self) -> dict[str, object]:
        """JSON-friendly copy (for plan.json)."""
        return {"mass_kg": self.mass_kg, "cog_m": [float(v) for v in self.cog_F]}


def bracket_box(spec: SensorSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The bracket as a box in the sensor frame: centre (3,) m, unit axis (3,) and size (w, w, length) m.

    It runs from just out of the flange face to the housing's back; None when those meet.
    """
    X_SF = np.linalg.inv(spec.X_FS)
    p_S_start = X_SF[:3, :3] @ np.array([0.0, 0.0, BRACKET_START_M]) + X_SF[:3, 3]
    p_S_end = np.asarray(spec.housing_center, float) - np.array([0.0, 0.0, spec.housing_size[2] / 2])
    axis = p_S_end - p_S_start
    length = float(np.linalg.norm(axis))
    if length < 1e-3:
        return None
    w = spec.bracket_width
    return (p_S_start + p_S_end) / 2, axis / length, np.array([w, w, max(length - BRACKET_GAP_M, 1e-3)])


def load_payload(spec: SensorSpec) -> Payload:
    """Sensor plus bracket from the sensor file's `payload` section (sensor mass, the bracket as a tube)."""
    try:
        raw = (yaml.safe_load(Path(spec.source).read_text()) or {})["payload"]
        m_sensor = float(raw["sensor_mass_kg"])
        wall = float(raw["bracket_wall_m"])
        density = float(raw["bracket_density_kg_m3"])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as e:
        raise VpdrakeError(f"sensor file {spec.source} has no usable payload section ({type(e).__name__}); "
                           "add payload: sensor_mass_kg, bracket_wall_m, bracket_density_kg_m3") from None
    if not (m_sensor > 0 and density > 0 and 0 < 2 * wall <= spec.bracket_width):
        raise VpdrakeError(f"sensor file {spec.source}: payload needs sensor_mass_kg > 0, density > 0 and "
                           f"0 < 2 x bracket_wall_m <= bracket_width_m ({spec.bracket_width})")
    R, p = spec.X_FS[:3, :3], spec.X_FS[:3, 3]
    masses = [m_sensor]
    cogs_F = [R @ np.asarray(spec.housing_center, float) + p]
    box = bracket_box(spec)
    if box is not None:
        centre_S, _, size = box
        inner = size[0] - 2 * wall
        masses.append(density * (size[0] * size[1] - inner * inner) * size[2])
        cogs_F.append(R @ centre_S + p)
    mass = float(sum(masses))
    cog = sum(m * c for m, c in zip(masses, cogs_F)) / mass
    return Payload(mass, np.asarray(cog, float))
