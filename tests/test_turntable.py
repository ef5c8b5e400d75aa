"""The turntable: its angle changes visibility exactly as rotating the part would (the plan's cells against the
views turned back, and against the independent ray caster on a mesh rotated by trimesh); the seventh joint
places and renders the part as that rotation; the rotation time against a simulated trapezoid; a small --turntable plan
verifies, and hand-edited turntable lines are refused (URScript, KRL, RAPID); bad input is one line, exit 2."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from raycast import raycast_coverage
from vpdrake.cell.config import CellConfig, cell_config_from_dict
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.cell.turntable import X_WP_at, rotation_time, turn_sequence
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.setups import candidate_setups
from vpdrake.setups.multi import part_samples, placed_samples
from vpdrake.setups.placement import setup_workpiece
from vpdrake.setups.turntable import on_turntable, support_z
from vpdrake.util.errors import VpdrakeError

TURNTABLE = {"axis_xy": [1.25, -0.6], "height": 0.05, "radius": 0.25, "limits_deg": [0, 270],
             "angles_deg": [0, 180], "speed_deg_s": 45, "accel_deg_s2": 90}
CLI = [sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())"]


def _cell(**turntable) -> CellConfig:
    return cell_config_from_dict({"turntable": {**TURNTABLE, **turntable}})


def _rz_about(axis_xy, deg: float) -> np.ndarray:
    """The rotation about the vertical through axis_xy, built here from scipy (not vpdrake's X_axis_rotation)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", deg, degrees=True).as_matrix()
    p = np.array([*axis_xy, 0.0])
    T[:3, 3] = p - T[:3, :3] @ p
    return T


@pytest.fixture(scope="module")
def flange_on_table():
    config = _cell()
    part = load_workpiece("flange")
    fixture = on_turntable(candidate_setups(part, config.table.top_z, 1)[0], part, config)
    return config, part, fixture


def _engine(config, part, X_WP):
    from vpdrake.coverage.engine import CoverageEngine

    wp = setup_workpiece(part, replace(candidate_setups(part, config.table.top_z, 1)[0], X_WP=X_WP))
    cfg = replace(config, workpiece_pose=tuple(wp.pose_xyzrpy), noise=False)
    samples = placed_samples(part_samples(part), X_WP, support_z(config))
    return CoverageEngine(cfg, wp, load_sensor_spec(), samples=samples)


def test_the_turntable_angle_changes_visibility_exactly_as_rotating_the_part(flange_on_table):
    from vpdrake.views.candidates import surface_views

    config, part, fixture = flange_on_table
    spec = load_sensor_spec()
    theta = 90.0
    X_WP = X_WP_at(config.turntable, fixture.X_WP, theta)
    assert np.allclose(X_WP, _rz_about(TURNTABLE["axis_xy"], theta) @ fixture.X_WP, atol=1e-12)
    turned, home = _engine(config, part, X_WP), _engine(config, part, fixture.X_WP)
    poses = surface_views(turned.samples, (spec.depth_min, spec.depth_max)).poses
    views = poses[np.random.default_rng(1).choice(len(poses), 30, replace=False)]
    R_back = _rz_about(TURNTABLE["axis_xy"], -theta)
    union = np.zeros(len(turned.samples), dtype=bool)
    for X_WS in views:
        at_theta = turned.measure_rays(X_WS)
        # The same patch of the part seen from the view turned back with the table: sample for sample.
        assert np.array_equal(at_theta, home.measure_rays(R_back @ X_WS))
        union |= at_theta
    assert union.sum() > 0.3 * len(union)
    # Independently: trimesh's rays on the part's mesh rotated by the angle, its own samples, no table.
    mesh_W = part.mesh.copy()
    mesh_W.apply_transform(_rz_about(TURNTABLE["axis_xy"], theta) @ fixture.X_WP)
    independent = raycast_coverage(mesh_W, views, spec.to_dict())
    w = turned.samples.areas
    assert w[union].sum() / w.sum() == pytest.approx(independent, abs=0.02)


def test_the_seventh_joint_turns_the_part_as_the_rotation_and_clears_the_arm(flange_on_table):
    from vpdrake.cell.turntable_plant import sweep_clearance, turntable_plant

    config, part, fixture = flange_on_table
    wp = setup_workpiece(part, fixture)
    cell = turntable_plant(replace(config, workpiece_pose=tuple(wp.pose_xyzrpy)), wp, load_sensor_spec())
    assert cell.plant.num_positions() == 7
    home = config.robot_model().home
    for deg in (0.0, 37.0, 180.0, 270.0):
        cell.set_positions(home, deg)
        assert np.allclose(cell.X_WP(), _rz_about(TURNTABLE["axis_xy"], deg) @ fixture.X_WP, atol=1e-9)
    d, _ = sweep_clearance(cell, home, 0.0, 270.0, config.collision_margin_m)
    assert d >= config.collision_margin_m


def test_a_turn_that_sweeps_the_part_into_the_arm_is_refused(tmp_path):
    from vpdrake.setups.turntable import clear_angles, sweep_problem

    # A 0.9 m bar along y on a table 0.5 m from the robot's base: turned 90 degrees it points into the base.
    path = tmp_path / "bar.obj"
    trimesh.creation.box((0.06, 0.9, 0.06)).export(path)
    config = cell_config_from_dict({"turntable": {**TURNTABLE, "axis_xy": [1.0, -0.6], "angles_deg": [0, 90]}})
    top = support_z(config)
    bar = load_workpiece(path, pose=(1.0, -0.6, top + 0.03, 0, 0, 0), table_z=top)
    setup = candidate_setups(bar, top, 1)[0]
    assert "turning the table from 0 to 90 deg" in sweep_problem(config, bar, load_sensor_spec(), setup, [0.0, 90.0])
    # The fixture keeps the angles it can be turned to and names why the rest are dropped.
    angles, why = clear_angles(config, bar, load_sensor_spec(), setup)
    assert angles == [0] and "from 0 to 90 deg" in why


def test_rotation_time_is_the_trapezoid_of_speed_and_acceleration():
    def simulated(d, v, a, dt=1e-5):
        # Accelerate at a up to v, cruise, brake at a once the braking distance reaches what is left; the
        # distance integrated step by step (trapezoidal rule), the time counted until the table stands still.
        x = s = t = 0.0
        while True:
            acc = -a if s * s / (2 * a) >= d - x else (a if s < v else 0.0)
            s_new = min(v, max(0.0, s + acc * dt))
            x += 0.5 * (s + s_new) * dt
            t += dt
            s = s_new
            if s == 0.0 and t > dt:
                assert x == pytest.approx(d, abs=1e-3)
                return t

    assert rotation_time(180, 45, 90) == pytest.approx(180 / 45 + 45 / 90, abs=1e-12)   # cruises
    assert rotation_time(10, 45, 90) == pytest.approx(2 * math.sqrt(10 / 90), abs=1e-12)  # never reaches 45 deg/s
    assert rotation_time(-90, 45, 90) == rotation_time(90, 45, 90)
    assert rotation_time(0, 45, 90) == 0.0
    for d, v, a in [(180, 45, 90), (10, 45, 90), (22.5, 45, 90), (270, 30, 200)]:
        assert rotation_time(d, v, a) == pytest.approx(simulated(d, v, a), abs=1e-4)
    tt = _cell(angles_deg=[90, 180]).turntable
    assert [(a, b) for a, b, _ in turn_sequence(tt, [90.0, 180.0])] == [(0, 90), (90, 180), (180, 0)]


def test_a_cell_without_a_turntable_writes_and_builds_what_it_did():
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from vpdrake.cell.diagram import populate_plant

    assert "turntable" not in CellConfig().to_dict()
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    handles = populate_plant(plant, CellConfig(), load_workpiece("flange"), load_sensor_spec(), "sensor")
    assert handles.turntable_geometry == [] and handles.turntable_joint is None
    assert not plant.HasBodyNamed("turntable")


@pytest.mark.parametrize("turntable,says", [
    ({"axis_xy": [2.3, -0.6]}, "overhangs the table"),
    ({"limits_deg": [180, 0], "angles_deg": []}, "reversed"),
    ({"angles_deg": [0, 400]}, "outside limits_deg"),
    ({"speed_deg_s": 0}, "speed_deg_s"),
    ({"command": {"output": 0}}, "its own lines"),
])
def test_bad_turntable_sections_are_one_line(turntable, says):
    with pytest.raises(VpdrakeError, match=says) as e:
        _cell(**turntable)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("cell,says", [
    (None, "the cell has no turntable"),
    ({"turntable": {**TURNTABLE, "axis_xy": [5.0, -0.6]}}, "overhangs the table"),
    ({"turntable": {**TURNTABLE, "limits_deg": [90, 0], "angles_deg": []}}, "reversed"),
])
def test_plan_turntable_bad_input_exits_2_in_one_line_before_any_work(tmp_path, cell, says):
    args = ["plan", "flange", "--turntable", "--out", str(tmp_path / "o")]
    if cell is not None:
        (tmp_path / "cell.yaml").write_text(yaml.safe_dump(cell))
        args += ["--cell", str(tmp_path / "cell.yaml")]
    r = subprocess.run(CLI + args, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "o").exists()


def _validates(kind: str, doc: dict) -> None:
    from jsonschema import Draft202012Validator
    from referencing import Registry, Resource

    from vpdrake.schemas import all_schemas, load_schema

    registry = Registry().with_resources((i, Resource.from_contents(s)) for i, s in all_schemas().items())
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
              for e in Draft202012Validator(load_schema(kind), registry=registry).iter_errors(doc)]
    assert not errors, errors[:5]


@pytest.fixture(scope="module")
def turntable_plan(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("turntable_plan")
    (tmp / "cell.yaml").write_text(yaml.safe_dump({"turntable": TURNTABLE}))
    out = tmp / "flange"
    r = subprocess.run(CLI + ["plan", "flange", "--cell", str(tmp / "cell.yaml"), "--turntable", "--time-limit", "10",
                              "--out", str(out)], capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
    return out, r


def test_a_turntable_plan_verifies_and_counts_the_turns_in_its_time(turntable_plan):
    out, r = turntable_plan
    doc = json.loads((out / "plan.json").read_text())
    (s,) = doc["setups"]
    assert s["turntable"]["angles_deg"] == [0, 180]
    groups = [json.loads((out / g / "plan.json").read_text()) for g in s["turntable"]["groups"]]
    cycles = sum(g["cycle"]["total_s"] for g in groups)
    turns = rotation_time(180, 45, 90) * 2                       # out to 180 and back home
    assert s["turntable"]["seconds"] == pytest.approx(turns, abs=1e-9) == doc["turntable_s"]
    assert doc["total_s"] == pytest.approx(cycles + turns, abs=1e-9)       # one fixture: no re-fixture
    script = (out / s["program"]).read_text()
    assert script.count("turn_table(180.000000)") == 1 and script.count("turn_table(0.000000)") == 1
    _validates("setups_plan", doc)
    for g in groups:
        _validates("plan", g)
    v = subprocess.run(CLI + ["verify", str(out)], capture_output=True, text=True, timeout=1200)
    assert v.returncode == 0, v.stdout[-3000:]
    assert "ok: turntable turns" in v.stdout and "ok: turntable cycle" in v.stdout


@pytest.mark.parametrize("controller", ["urscript", "krl", "rapid"])
def test_hand_edited_turntable_lines_are_refused(turntable_plan, tmp_path, controller):
    from vpdrake.controllers import load_controller
    from vpdrake.setups.turntable_program import DOC, check_program, write_program

    out, _ = turntable_plan
    setup = tmp_path / "setup_1"
    shutil.copytree(out / "setup_1", setup)
    doc = json.loads((setup / DOC).read_text())
    doc["controller"] = controller
    text = json.dumps(doc, indent=2) + "\n"
    (setup / DOC).write_text(text)
    write_program(setup, doc, text)
    checks, seconds = check_program(setup, doc, text)
    assert all(c.ok for c in checks), [c.detail for c in checks if not c.ok]
    assert seconds == pytest.approx(doc["turntable_s"], abs=1e-9)
    main = setup / load_controller(controller).program_files[0]
    original = main.read_text()
    turn = next(line for line in original.split("\n") if "180.000000" in line)
    for edited in (original.replace(turn, turn.replace("180.000000", "90.000000")),   # another angle
                   original.replace(turn + "\n", "")):                                   # the turn left out
        main.write_text(edited)
        checks, _ = check_program(setup, doc, text)
        failed = {c.name.split(" (")[0] for c in checks if not c.ok}
        assert {"turntable program", "turntable turns"} <= failed, [c.detail for c in checks]


def _depth(config, workpiece, spec, X_WC: np.ndarray, joint_deg: float | None) -> np.ndarray:
    """Drake's depth image from a camera fixed at X_WC in the cell; joint_deg: the part turned by the seventh joint."""
    from pydrake.geometry import ColorRenderCamera, MakeRenderEngineVtk, RenderEngineVtkParams
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import RgbdSensor

    from vpdrake.cell.diagram import make_depth_camera, populate_plant

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    sg.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    handles = populate_plant(plant, config, workpiece, spec, "sensor", turntable_joint=joint_deg is not None)
    plant.Finalize()
    depth = make_depth_camera(spec)
    camera = builder.AddSystem(RgbdSensor(sg.world_frame_id(), RigidTransform(X_WC),
                                          ColorRenderCamera(depth.core(), False), depth))
    builder.Connect(sg.get_query_output_port(), camera.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    if joint_deg is not None:
        handles.turntable_joint.set_angle(plant.GetMyMutableContextFromRoot(context), math.radians(joint_deg))
    return camera.depth_image_32F_output_port().Eval(camera.GetMyContextFromRoot(context)).data[:, :, 0].copy()


# At 72 degrees the renderer's polygon of the disc's rim maps onto itself (as at 180: no pixel differs there,
# but the flange is symmetric at 180); at 120 the rim turns with the joint in one plant and stands still in the
# other, so its pixels differ (0.21 % of the image; at 72 and 180, none).
@pytest.mark.parametrize("theta,rim_share", [(72.0, 0.0), (120.0, 0.003)])
def test_the_seventh_joint_renders_the_part_as_the_cell_at_that_angle(flange_on_table, theta, rim_share):
    """Drake's own depth image: the part turned by the plant's seventh joint against the cell built at the angle."""
    config, part, fixture = flange_on_table
    spec = load_sensor_spec().scaled(320)
    home = setup_workpiece(part, fixture)
    turned = setup_workpiece(part, replace(fixture, X_WP=X_WP_at(config.turntable, fixture.X_WP, theta)))
    # A camera 0.45 m above and beside the axis, looking down at the part at 35 degrees off vertical.
    from scipy.spatial.transform import Rotation

    X_WC = np.eye(4)
    X_WC[:3, :3] = Rotation.from_euler("xz", [180 + 35, 20], degrees=True).as_matrix()
    X_WC[:3, 3] = [TURNTABLE["axis_xy"][0], TURNTABLE["axis_xy"][1] - 0.3, config.table.top_z + 0.45]
    by_joint = _depth(replace(config, workpiece_pose=tuple(home.pose_xyzrpy)), home, spec, X_WC, theta)
    at_angle = _depth(replace(config, workpiece_pose=tuple(turned.pose_xyzrpy)), turned, spec, X_WC, None)
    on_part = np.isfinite(at_angle) & (at_angle > 0)
    both = on_part & np.isfinite(by_joint)
    diff = np.abs(by_joint[both] - at_angle[both])
    assert on_part.mean() > 0.2
    mismatched = (np.isfinite(by_joint) != np.isfinite(at_angle)).sum() + (diff > 1e-5).sum()
    assert mismatched <= rim_share * on_part.size
    # And the joint does turn it: the image at the fixture's own pose differs.
    assert np.abs(_depth(replace(config, workpiece_pose=tuple(home.pose_xyzrpy)), home, spec, X_WC, 0.0)[on_part]
                  - at_angle[on_part]).max() > 0.01


def test_a_turntable_json_whose_angle_was_edited_is_refused_even_with_its_program_rewritten(turntable_plan, tmp_path):
    from vpdrake.setups.turntable_program import DOC, write_program

    out, _ = turntable_plan
    folder = tmp_path / "flange"
    shutil.copytree(out, folder)
    doc = json.loads((folder / "setup_1" / DOC).read_text())
    doc["groups"][1]["angle_deg"] = 90.0
    doc["turntable_s"] = sum(s for _, _, s in turn_sequence(_cell().turntable, [0.0, 90.0]))
    text = json.dumps(doc, indent=2) + "\n"
    (folder / "setup_1" / DOC).write_text(text)
    write_program(folder / "setup_1", doc, text)      # the program and its turns agree with the edit
    v = subprocess.run(CLI + ["verify", str(folder)], capture_output=True, text=True, timeout=1200)
    assert v.returncode == 1
    assert "FAILED: turntable angles: table_180: its part pose" in v.stdout, v.stdout[-2000:]
