"""Setups on a turntable: each fixture of the part is seen at several table angles, one cell per angle.

A fixture (how the part rests on the disc) is a setup as in vpdrake.setups.placement, rested on the
turntable's top and centred on its axis; at table angle a its part frame is the fixture's turned about
the axis (vpdrake.cell.turntable.X_WP_at). Each angle is a cell of its own for candidates, reachability
and visibility (the disc is the same shape at every angle, so only the part moves); the turns between
them happen with the arm parked at home, checked on the plant whose seventh joint is the table's.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.cell.turntable import TurntableConfig, X_WP_at, turn_sequence
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.setups.placement import Setup, _rest_on_table
from vpdrake.util.errors import VpdrakeError


@dataclass(frozen=True)
class AngleCell:
    """One (fixture, table angle) cell: the fixture's position in the plan, the angle and the part placed there."""

    fixture: int          # index into the placed fixtures (0-based)
    angle_deg: float
    setup: Setup          # X_WP at this angle; index = the fixture's


def support_z(config: CellConfig) -> float:
    """Where the part rests in this cell: the turntable's top, or the table top without one."""
    tt = config.turntable
    return config.table.top_z if tt is None else tt.top_z(config.table.top_z)


def require_turntable(config: CellConfig) -> TurntableConfig:
    """The cell's turntable, or the one-line refusal of --turntable in a cell without one."""
    if config.turntable is None:
        raise VpdrakeError("--turntable: the cell has no turntable; add a turntable: section to the cell file "
                           "(--cell cell.yaml; docs/setups.md, Turntable)")
    return config.turntable


def on_turntable(setup: Setup, workpiece: Workpiece, config: CellConfig) -> Setup:
    """The same resting face on the turntable's top, the footprint centred on its axis (the table angle at home)."""
    tt = require_turntable(config)
    X = _rest_on_table(setup.X_WP[:3, :3], workpiece, np.asarray(tt.axis_xy, dtype=float), support_z(config))
    return replace(setup, X_WP=X)


def angle_cells(fixture: int, setup: Setup, turntable: TurntableConfig, angles: list[float]) -> list[AngleCell]:
    """The fixture at each of the given table angles."""
    return [AngleCell(fixture, a, replace(setup, X_WP=X_WP_at(turntable, setup.X_WP, a))) for a in angles]


def clear_angles(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, setup: Setup) -> tuple[list[float], str]:
    """The table's angles the fixture can be turned to with the arm at home, and why the others cannot ("" if all).

    The table turns up from its home angle through the groups and back, so it sweeps the range up to its largest
    angle: the angles before the first turn that brings the part into the arm are kept, the rest dropped."""
    tt = require_turntable(config)
    angles = list(tt.angles())
    for k in range(1, len(angles) + 1):
        why = sweep_problem(config, workpiece, spec, setup, angles[:k])
        if why:
            return angles[:k - 1], why
    return angles, ""


def footprint_problem(setup: Setup, workpiece: Workpiece, config: CellConfig) -> str:
    """Why the part does not sit on the disc (its footprint beyond the disc's edge), or ""."""
    tt = require_turntable(config)
    v = workpiece.mesh.vertices @ setup.X_WP[:3, :3].T + setup.X_WP[:3, 3]
    r = float(np.max(np.hypot(v[:, 0] - tt.axis_xy[0], v[:, 1] - tt.axis_xy[1])))
    low = v[:, 2] <= v[:, 2].min() + 1e-3
    foot = float(np.max(np.hypot(v[low, 0] - tt.axis_xy[0], v[low, 1] - tt.axis_xy[1])))
    if foot > tt.radius + 1e-6:
        return (f"its footprint reaches {foot:.3f} m from the turntable's axis, beyond the disc's radius "
                f"{tt.radius:g} m (the part reaches {r:.3f} m); a larger turntable.radius or another fixture")
    return ""


def sweep_problem(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, setup: Setup,
                  angles: list[float]) -> str:
    """Why the table cannot turn the fixture through its angles with the arm at home (part or disc within the
    cell's collision margin of the arm or sensor on the way), or ""."""
    from vpdrake.cell.turntable_plant import sweep_clearance, turntable_plant
    from vpdrake.setups.placement import setup_workpiece

    tt = require_turntable(config)
    wp = setup_workpiece(workpiece, setup)
    cell = turntable_plant(replace(config, workpiece_pose=tuple(wp.pose_xyzrpy)), wp, spec)
    home = config.robot_model().home
    for a, b, _ in turn_sequence(tt, angles):
        d, at = sweep_clearance(cell, home, a - tt.home_deg, b - tt.home_deg, config.collision_margin_m)
        if d < config.collision_margin_m:
            return (f"turning the table from {a:g} to {b:g} deg brings the part within {1000 * d:.1f} mm of the arm "
                    f"at home (at {at + tt.home_deg:g} deg; margin {1000 * config.collision_margin_m:g} mm)")
    return ""


def turntable_seconds(turntable: TurntableConfig, angles: list[float]) -> float:
    """The table's rotation time in one fixture's program: home, each group's angle in order, home."""
    return float(sum(t for _, _, t in turn_sequence(turntable, angles)))
