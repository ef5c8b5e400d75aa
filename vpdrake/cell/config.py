"""The cell as data: robot base, table, workpiece and sensor, loadable from YAML (defaults = the seed's cell)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from vpdrake.util.errors import VpdrakeError


@dataclass(frozen=True)
class TableConfig:
    """A box table; its top face is the plane the robot and the workpiece stand on."""

    center_xy: tuple[float, float] = (1.1, -0.6)
    size_xy: tuple[float, float] = (2.4, 2.2)
    top_z: float = 1.02
    thickness: float = 0.05


@dataclass(frozen=True)
class CellConfig:
    """Everything that defines a cell; the seed's setup is the default.

    `workpiece` is a bundled name or a mesh file (None: the default part); `workpiece_pose` is
    (x, y, z, roll, pitch, yaw) of the part frame in the world (None: the part's default pose).
    """

    robot_base_xyzrpy: tuple[float, float, float, float, float, float] = (0.5, -0.6, 1.02, 0.0, 0.0, 0.0)
    table: TableConfig = field(default_factory=TableConfig)
    workpiece: str | None = None
    workpiece_units: str = "m"
    workpiece_pose: tuple[float, ...] | None = None
    sensor_file: str | None = None
    camera_model: str = "stereo"  # "stereo" (both N35 cameras must see a point) or "single"
    noise: bool = True
    noise_seed: int = 0
    collision_margin_m: float = 0.01

    def to_dict(self) -> dict[str, Any]:
        """Plain-data copy, for saving next to every output."""
        return asdict(self)


def cell_config_from_dict(raw: dict[str, Any]) -> CellConfig:
    """Build a CellConfig from plain data, rejecting unknown keys with a clear message."""
    known = {f.name for f in fields(CellConfig)}
    unknown = set(raw) - known
    if unknown:
        raise VpdrakeError(f"unknown cell keys {sorted(unknown)}; known keys are {sorted(known)}")
    raw = dict(raw)
    if "table" in raw:
        table_raw = raw["table"] or {}
        tknown = {f.name for f in fields(TableConfig)}
        if set(table_raw) - tknown:
            raise VpdrakeError(f"unknown table keys {sorted(set(table_raw) - tknown)}; known: {sorted(tknown)}")
        raw["table"] = TableConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in table_raw.items()})
    for key in ("robot_base_xyzrpy", "workpiece_pose"):
        if raw.get(key) is not None:
            raw[key] = tuple(float(v) for v in raw[key])
    return CellConfig(**raw)


def load_cell_config(path: str | Path) -> CellConfig:
    """Read a cell description YAML file (keys as in CellConfig)."""
    path = Path(path)
    if not path.is_file():
        raise VpdrakeError(f"cell file {path} not found; pass an existing YAML file")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise VpdrakeError(f"cell file {path} is not valid YAML ({e.__class__.__name__}); fix its syntax") from None
    return cell_config_from_dict(raw)
