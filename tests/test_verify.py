"""`vpdrake verify` as a gate, and the exported URScript read back without the writer's code.

One plan per module (flange, 4 views); every hand edit the issue lists fails with exit 1 and names
its line, the unedited program passes the full replay, and a plan.json and program edited
consistently (so the text checks pass) fail the replay.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

import movej_reader
import plan_folder
from drake_collisions import CellCollisions, rotvec_matrix
from plan_folder import run_vpdrake as vpdrake
from vpdrake.controllers import cell_motion
from vpdrake.util.folders import N35_DIR


@pytest.fixture(scope="module")
def planned(flange_plan) -> Path:
    """conftest's flange plan (4 views): read only, each edit works on a copy."""
    return flange_plan[0]


def _copy(planned: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "prog"
    shutil.copytree(planned, dst)
    return dst


def _lines(folder: Path) -> list[str]:
    return (folder / "program.script").read_text().splitlines()


def _write(folder: Path, lines: list[str]) -> None:
    (folder / "program.script").write_text("\n".join(lines) + "\n")


def _index(lines: list[str], pattern: str, nth: int = 0) -> int:
    """0-based index of the nth line matching the regex."""
    return [i for i, line in enumerate(lines) if re.search(pattern, line)][nth]


# --- the unedited program -------------------------------------------------------------------------

def test_the_unedited_program_passes_the_full_replay(planned: Path, tmp_path: Path) -> None:
    """verify's replay, every check passed, its figures against independent ones: the ray caster's coverage, the
    movej reader's cycle, Drake's clearance and the joint limits' margin on a plant of the URDF built by the tests
    (tests/drake_collisions.py), over the program's own targets."""
    out = tmp_path / "verify.json"
    r = vpdrake("verify", str(planned / "program.script"), "--json", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    v = json.loads(out.read_text())
    doc = json.loads((planned / "plan.json").read_text())
    assert v["ok"] and v["replayed"] and v["problems"] == []
    names = {c["name"] for c in v["checks"]}
    assert {"program text", "statements", "speed and acceleration", "tcp and payload",
            "targets, settle and capture", "cycle time", "joint positions", "joint velocities", "collisions",
            "coverage"} <= names
    # The robot can only hide what the ray caster (no robot) sees; sampling differs by ~1/sqrt(n).
    assert v["coverage"]["total_area"] == pytest.approx(plan_folder.raycast(planned), abs=0.015)
    assert v["cycle_s"] == pytest.approx(plan_folder.program_cycle(planned)["total_s"], rel=1e-9)
    cell = CellCollisions.of_plan_folder(planned)
    targets = [m.q for m in movej_reader.read_program((planned / "program.script").read_text()).moves]
    # Straight joint moves: each joint's extremes lie at the targets.
    assert v["joint_limit_margin_rad"] == pytest.approx(min(cell.limit_margin(q) for q in targets), abs=1e-9)
    every, env, _ = cell.path_clearances(targets, step=0.01)
    assert min(every, env) >= doc["cell"]["collision_margin_m"]
    assert v["min_clearance_m"] == pytest.approx(every, abs=1e-3)
    assert 0 < v["peak_velocity_fraction"] <= 1 + 1e-6


# --- every hand edit fails with exit 1 and says where ---------------------------------------------

def _insert_after(pattern: str, text: str):
    def edit(lines: list[str]) -> int:
        i = _index(lines, pattern) + 1
        lines.insert(i, text)
        return i
    return edit


def _delete(pattern: str, nth: int = 0):
    def edit(lines: list[str]) -> int:
        i = _index(lines, pattern, nth)
        del lines[i]
        return i
    return edit


def _replace(pattern: str, text: str):
    def edit(lines: list[str]) -> int:
        i = _index(lines, pattern)
        lines[i] = text
        return i
    return edit


def _swap_views(lines: list[str]) -> int:
    """Swap the joint lists of view 0 and view 1 (the markers stay where they were)."""
    i, j = _index(lines, r"# view 0$"), _index(lines, r"# view 1$")
    qi, qj = (re.search(r"\[[^\]]*\]", lines[k]).group(0) for k in (i, j))
    lines[i], lines[j] = lines[i].replace(qi, qj), lines[j].replace(qj, qi)
    return i


EDITS = {
    "inserted popup": (_insert_after(r"^  capture\(0\)$", '  popup("operator: check the part")'), "statements"),
    "inserted movel": (_insert_after(r"^  capture\(1\)$", "  movel(p[0.9, -0.6, 1.6, 0.0, 3.14, 0.0], a=0.5, v=0.1)"),
                       "statements"),
    "digital out 7": (_insert_after(r"^  settle = ", "  set_standard_digital_out(7, True)"), "statements"),
    "removed capture(1)": (_delete(r"^  capture\(1\)$"), "targets, settle and capture"),
    "removed sleep(settle)": (_delete(r"^  sleep\(settle\)$", 2), "targets, settle and capture"),
    "speed = 100.0": (_replace(r"^  speed = ", "  speed = 100.0"), "speed and acceleration"),
    "accel = 1000.0": (_replace(r"^  accel = ", "  accel = 1000.0"), "speed and acceleration"),
    "views swapped": (_swap_views, "targets, settle and capture"),
}


@pytest.mark.parametrize("name", list(EDITS))
def test_each_hand_edit_fails_and_says_where(planned: Path, tmp_path: Path, name: str) -> None:
    edit, failing = EDITS[name]
    folder = _copy(planned, tmp_path)
    lines = _lines(folder)
    i = edit(lines)
    _write(folder, lines)
    r = vpdrake("verify", str(folder / "program.script"))
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"FAILED: program text: line {i + 1} " in r.stdout, r.stdout
    assert f"FAILED: {failing}: " in r.stdout, r.stdout
    assert "not replayed" in r.stdout and "Traceback" not in r.stderr


def _with_a_via_point(planned: Path, tmp_path: Path) -> Path:
    """The plan with a via-point halfway home -> view 0 (same straight path), its cycle and program regenerated."""
    from vpdrake.cell.config import cell_config_from_dict
    from vpdrake.controllers.urscript.writer import program_from_plan
    from vpdrake.planning.movej import program_timeline

    folder = _copy(planned, tmp_path)
    doc = json.loads((folder / "plan.json").read_text())
    wps = doc["program"]["waypoints"]
    mid = (np.asarray(wps[0]["joints"]) + np.asarray(wps[1]["joints"])) / 2
    wps.insert(1, {"kind": "via", "joints": mid.tolist()})
    params = cell_motion(cell_config_from_dict(doc["cell"]))
    doc["cycle"] = program_timeline([(w["kind"], w["joints"], w.get("view")) for w in wps], params).cycle
    text = json.dumps(doc, indent=2) + "\n"
    (folder / "plan.json").write_text(text)
    (folder / "program.script").write_text(program_from_plan(doc, text))
    return folder


def test_a_via_points_base_joint_moved_fails_and_says_where(planned: Path, tmp_path: Path) -> None:
    folder = _with_a_via_point(planned, tmp_path)
    from vpdrake.planning.verification import load_inputs, static_checks

    assert all(c.ok for c in static_checks(load_inputs(folder / "program.script"))[0])  # the via plan itself is fine
    lines = _lines(folder)
    i = _index(lines, r"# via$")
    q = re.search(r"\[([^,]*),", lines[i]).group(1)
    lines[i] = lines[i].replace(f"[{q},", f"[{float(q) + 0.5:.12f},", 1)
    _write(folder, lines)
    r = vpdrake("verify", str(folder / "program.script"))
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"FAILED: program text: line {i + 1} " in r.stdout
    assert f"FAILED: targets, settle and capture: line {i + 1}: movej target is +0.5000 rad off" in r.stdout
    assert "base joint" in r.stdout


def test_a_blended_program_verifies_and_its_blend_is_checked(planned: Path, tmp_path: Path) -> None:
    """The via-point plan with the cell blending (r = 0.05 m at the via): the replay passes on the
    blended timeline, its cycle is the blend's overlap shorter, and the via's r removed by hand fails."""
    from vpdrake.cell.config import cell_config_from_dict
    from vpdrake.controllers.urscript.writer import program_from_plan
    from vpdrake.planning.movej import program_timeline

    folder = _with_a_via_point(planned, tmp_path)
    doc = json.loads((folder / "plan.json").read_text())
    flat_total = doc["cycle"]["total_s"]
    doc["cell"]["motion"]["blend_m"] = 0.05
    wps = doc["program"]["waypoints"]
    for w in wps:
        if w["kind"] == "via":
            w["blend_m"] = 0.05
    params = cell_motion(cell_config_from_dict(doc["cell"]))
    timeline = program_timeline([(w["kind"], w["joints"], w.get("view"), w.get("blend_m", 0.0)) for w in wps], params)
    assert timeline.blends.max() > 0  # a via on the straight move: the blend is granted
    doc["cycle"] = timeline.cycle
    text = json.dumps(doc, indent=2) + "\n"
    (folder / "plan.json").write_text(text)
    (folder / "program.script").write_text(program_from_plan(doc, text))
    lines = _lines(folder)
    i = _index(lines, r"# via$")
    assert ", r=0.05)" in lines[i]
    # The movej reader's cycle of the blended program, by the stated rule (tau = sqrt(2 r / reach / a) capped at
    # the ramps), is the timeline's, and shorter than the program read without its blend by that overlap.
    blended = plan_folder.program_cycle(folder)
    assert blended["total_s"] == pytest.approx(doc["cycle"]["total_s"], rel=1e-9)
    flat = movej_reader.read_program("\n".join(lines))
    for m in flat.moves:
        m.r = 0.0
    flat_motion = movej_reader.motion_time(flat)
    assert flat_motion == pytest.approx(flat_total - doc["cycle"]["settle_s"] - doc["cycle"]["capture_s"], rel=1e-9)
    reach = yaml.safe_load((plan_folder.MODELS / doc["cell"]["robot"] / "robot.yaml").read_text())["reach_m"]
    tau = math.sqrt(2 * 0.05 / reach / doc["cell"]["motion"]["accel"])
    assert 0 < flat_motion - blended["motion_s"] <= tau + 1e-12
    r = vpdrake("verify", str(folder / "program.script"), "--json", str(tmp_path / "v.json"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert json.loads((tmp_path / "v.json").read_text())["cycle_s"] == pytest.approx(blended["total_s"], rel=1e-9)
    lines[i] = lines[i].replace(", r=0.05)", ")")
    _write(folder, lines)
    r = vpdrake("verify", str(folder / "program.script"))
    assert r.returncode == 1, r.stdout + r.stderr
    # One 0.14 s overlap is within the cycle check's 2 %: the regenerated text is what catches it.
    assert f"FAILED: program text: line {i + 1} " in r.stdout and "not replayed" in r.stdout


def test_speed_fraction_is_the_one_edit_allowed(planned: Path, tmp_path: Path) -> None:
    from vpdrake.planning.verification import load_inputs, static_checks

    folder = _copy(planned, tmp_path)
    doc = json.loads((folder / "plan.json").read_text())
    lines = _lines(folder)
    i = _index(lines, r"^  speed_fraction = ")
    lines[i] = lines[i].replace("speed_fraction = 1.0", "speed_fraction = 0.5")
    _write(folder, lines)
    checks, prog, timeline = static_checks(load_inputs(folder / "program.script"))
    assert all(c.ok for c in checks), [c for c in checks if not c.ok]
    # Half speed, quarter acceleration: by the movej reader every move takes twice as long, settle and capture do
    # not scale; verify's timeline is that.
    full, half = plan_folder.program_cycle(planned), plan_folder.program_cycle(folder)
    assert half["motion_s"] == pytest.approx(2 * full["motion_s"], rel=1e-12) and full["motion_s"] > 1.0
    assert (half["settle_s"], half["capture_s"]) == (full["settle_s"], full["capture_s"])
    assert timeline.total_s == pytest.approx(half["total_s"], rel=1e-9)
    assert doc["cycle"]["total_s"] == pytest.approx(full["total_s"], rel=1e-9)
    lines[i] = lines[i].replace("speed_fraction = 0.5", "speed_fraction = 1.5")
    _write(folder, lines)
    checks, _, _ = static_checks(load_inputs(folder / "program.script"))
    assert not checks[0].ok and f"line {i + 1} " in checks[0].detail


def test_a_consistent_plan_and_program_edit_fails_the_replay(planned: Path, tmp_path: Path) -> None:
    """View 0 moved to home in plan.json, cycle and program regenerated: the text checks pass, the replay fails."""
    from vpdrake.cell.config import cell_config_from_dict
    from vpdrake.controllers.urscript.writer import program_from_plan
    from vpdrake.planning.movej import program_timeline

    folder = _copy(planned, tmp_path)
    doc = json.loads((folder / "plan.json").read_text())
    wps = doc["program"]["waypoints"]
    k = next(n for n, w in enumerate(wps) if w["kind"] == "view" and w["view"] == 0)
    wps[k]["joints"] = wps[0]["joints"]  # home looks down beside the robot base, away from the part
    params = cell_motion(cell_config_from_dict(doc["cell"]))
    doc["cycle"] = program_timeline([(w["kind"], w["joints"], w.get("view")) for w in wps], params).cycle
    text = json.dumps(doc, indent=2) + "\n"
    (folder / "plan.json").write_text(text)
    (folder / "program.script").write_text(program_from_plan(doc, text))
    out = tmp_path / "v.json"
    r = vpdrake("verify", str(folder / "program.script"), "--json", str(out))
    assert r.returncode == 1, r.stdout + r.stderr
    v = json.loads(out.read_text())
    by_name = {c["name"]: c for c in v["checks"]}
    static = ("program text", "statements", "speed and acceleration", "tcp and payload",
              "targets, settle and capture", "cycle time")
    assert all(by_name[n]["ok"] for n in static) and v["replayed"]
    assert not by_name["coverage"]["ok"] and "view 0" in by_name["coverage"]["detail"]


@pytest.mark.parametrize("case", ["missing", "binary", "plan without cell"])
def test_bad_input_is_exit_2(planned: Path, tmp_path: Path, case: str) -> None:
    folder = _copy(planned, tmp_path)
    program = folder / "program.script"
    if case == "missing":
        program.unlink()
    elif case == "binary":
        program.write_bytes(b"\x00\x01\x02movej\xff\xfe")
    else:
        doc = json.loads((folder / "plan.json").read_text())
        del doc["cell"]
        (folder / "plan.json").write_text(json.dumps(doc))
    r = vpdrake("verify", str(program))
    assert r.returncode == 2, r.stdout + r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


# --- the program read back with an independent reader ---------------------------------------------

NUM = r"-?\d+\.\d+"
VEC = rf"{NUM}(?:, {NUM})*"


def _read(text: str) -> dict:
    """The program's numbers by regex: movej targets with the line that follows, variables, tcp, payload."""
    moves = [(np.array([float(v) for v in m.group(1).split(", ")]), m.group(2))
             for m in re.finditer(rf"^  movej\(\[({VEC})\], a=accel, v=speed\)  # (\w+(?: \d+)?)$", text, re.M)]
    var = {m.group(1): m.group(2) for m in re.finditer(r"^  (speed_fraction|speed|accel|settle) = (.*?)(?:  #.*)?$",
                                                       text, re.M)}
    tcp = re.search(rf"^  set_tcp\(p\[({VEC})\]\)$", text, re.M).group(1)
    pay = re.search(rf"^  set_target_payload\(({NUM}), \[({VEC})\], \[({VEC})\]\)$", text, re.M)
    after_views = re.findall(r"# view (\d+)\n  sleep\(settle\)\n  capture\((\d+)\)\n", text)
    return {"moves": moves, "vars": var, "tcp": np.array([float(v) for v in tcp.split(", ")]),
            "mass": float(pay.group(1)), "cog": np.array([float(v) for v in pay.group(2).split(", ")]),
            "inertia": np.array([float(v) for v in pay.group(3).split(", ")]),
            "after_views": after_views}


def test_program_numbers_match_plan_and_cell(planned: Path) -> None:
    text = (planned / "program.script").read_text()
    doc = json.loads((planned / "plan.json").read_text())
    p = _read(text)
    motion = doc["cell"]["motion"]
    # Joint targets, in order, and each view followed by settle and its capture.
    wps = doc["program"]["waypoints"]
    assert [k for _, k in p["moves"]] == [w["kind"] + (f" {w['view']}" if w["kind"] == "view" else "") for w in wps]
    for (q, _), w in zip(p["moves"], wps):
        np.testing.assert_allclose(q, w["joints"], rtol=0, atol=1e-11)
    views = [q for q, k in p["moves"] if k.startswith("view")]
    np.testing.assert_allclose(views, [v["joints"] for v in doc["views"]], rtol=0, atol=1e-11)
    assert p["after_views"] == [(str(i), str(i)) for i in range(len(doc["views"]))]
    # a and v: the cell's motion parameters at speed_fraction 1.
    f = float(p["vars"]["speed_fraction"])
    speed = float(re.fullmatch(rf"({NUM}) \* speed_fraction", p["vars"]["speed"]).group(1)) * f
    accel = float(re.fullmatch(rf"({NUM}) \* speed_fraction \* speed_fraction", p["vars"]["accel"]).group(1)) * f * f
    settle = float(p["vars"]["settle"])
    assert (f, speed, accel, settle) == (1.0, motion["speed"], motion["accel"], motion["settle_s"])
    # The cycle by the program's own targets, a, v and sleeps (the tests' movej reader; a capture waiting on the
    # sensor: the cell's capture time) is plan.json's.
    cycle = plan_folder.program_cycle(planned)
    for key in ("motion_s", "settle_s", "capture_s", "total_s"):
        assert cycle[key] == pytest.approx(doc["cycle"][key], rel=1e-9, abs=1e-12), key
    assert cycle["settle_s"] == pytest.approx(len(views) * settle) and cycle["motion_s"] > 1.0
    # Header: coverage, cycle, the part's and plan.json's sha256.
    assert f"# coverage: {doc['coverage']['reachable']:.4f} of the reachable area" in text
    assert f"# cycle: {doc['cycle']['total_s']:.3f} s" in text
    part = (planned / doc["workpiece"]["source"]).read_bytes()  # the folder's copy of the mesh
    assert f"# part sha256: {hashlib.sha256(part).hexdigest()}\n" in text
    assert f"# plan.json sha256: {hashlib.sha256((planned / 'plan.json').read_bytes()).hexdigest()}\n" in text
    # The handshake the cell asks for: pulse, then wait for the acknowledgement with a timeout and a popup.
    cap = doc["cell"]["capture"]
    assert cap["handshake"] == "digital_out"
    assert f"set_standard_digital_out({cap['trigger_output']}, True)" in text
    assert f"get_standard_digital_in({cap['ack_input']})" in text and "popup(" in text and "halt" in text


def test_tcp_composed_with_drake_fk_is_every_planned_view(planned: Path, ur10e_drake) -> None:
    """X_W_tool0 from Drake's own URDF FK (conftest's plant), times the program's set_tcp, is plan.json's X_WS for
    every view."""
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

    doc = json.loads((planned / "plan.json").read_text())
    p = _read((planned / "program.script").read_text())
    X_FS = np.eye(4)
    X_FS[:3, :3], X_FS[:3, 3] = rotvec_matrix(p["tcp"][3:]), p["tcp"][:3]
    xyzrpy = doc["cell"]["robot_base_xyzrpy"]
    X_WB = RigidTransform(RollPitchYaw(xyzrpy[3:]), xyzrpy[:3]).GetAsMatrix4()
    views = [q for q, k in p["moves"] if k.startswith("view")]
    assert len(views) == len(doc["views"]) == 4
    for q, v in zip(views, doc["views"]):
        X_WS = X_WB @ ur10e_drake.X_B(q) @ X_FS
        np.testing.assert_allclose(X_WS[:3, 3], v["position"], rtol=0, atol=1e-9)
        R = RotationMatrix(Quaternion(*v["quaternion_wxyz"])).matrix()
        np.testing.assert_allclose(X_WS[:3, :3], R, rtol=0, atol=1e-9)
    # The README's mount is given in ee_link (x out of the flange): ur_description puts ee_link at
    # rpy (0, 0, pi/2) and tool0 at rpy (-pi/2, 0, 0) in wrist_3_link, so R_tool0_ee = Rx(-pi/2)^T Rz(pi/2).
    Rx = RollPitchYaw(-math.pi / 2, 0, 0).ToRotationMatrix().matrix()
    Rz = RollPitchYaw(0, 0, math.pi / 2).ToRotationMatrix().matrix()
    R_tool0_ee = Rx.T @ Rz
    mount = yaml.safe_load((N35_DIR / "n35.yaml").read_text())["mount"]
    assert mount["parent"] == "ee_link"
    np.testing.assert_allclose(X_FS[:3, 3], R_tool0_ee @ np.array(mount["position_m"]), rtol=0, atol=1e-9)
    axis = np.array(mount["z_axis"]) / np.linalg.norm(mount["z_axis"])
    np.testing.assert_allclose(X_FS[:3, 2], R_tool0_ee @ axis, rtol=0, atol=1e-9)


def test_payload_is_the_sensor_and_bracket_drake_draws(planned: Path) -> None:
    """set_target_payload against the Drake cell's own housing and bracket shapes, weighed with trimesh: mass, centre
    of mass and the inertia tensor about it in the flange axes ([Ixx, Iyy, Izz, Ixy, Ixz, Iyz])."""
    import trimesh
    from pydrake.planning import RobotDiagramBuilder

    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.diagram import populate_plant
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import load_workpiece

    text = (planned / "program.script").read_text()
    assert "set_payload(" not in text
    p = _read(text)
    raw = yaml.safe_load((N35_DIR / "n35.yaml").read_text())["payload"]
    spec = load_sensor_spec()
    builder = RobotDiagramBuilder(time_step=0.0)
    populate_plant(builder.plant(), CellConfig(), load_workpiece("flange"), spec, mode="robot")
    builder.plant().Finalize()
    diagram = builder.Build()
    plant, sg = diagram.plant(), diagram.scene_graph()
    inspector = sg.model_inspector()
    body = plant.GetBodyByName("n35_sensor")
    # The collision (proximity) shapes the checker uses, by name without the model-instance scope.
    by_short = {inspector.GetName(g).split("::")[-1]: g for g in plant.GetCollisionGeometriesForBody(body)}
    assert set(by_short) == {"n35_housing_collision", "n35_bracket_collision"}
    X_FS = spec.X_FS
    # Sensor: its mass as a solid box of the housing's size and pose.
    g = by_short["n35_housing_collision"]
    box = inspector.GetShape(g)
    X_SH = inspector.GetPoseInFrame(g).GetAsMatrix4()
    housing = trimesh.creation.box(extents=(box.width(), box.depth(), box.height()), transform=X_FS @ X_SH)
    housing.density = raw["sensor_mass_kg"] / housing.volume
    # Bracket: the bracket box as a tube (outer box minus the inner one) of the stated wall and density.
    g = by_short["n35_bracket_collision"]
    box = inspector.GetShape(g)
    w, d, L = box.width(), box.depth(), box.height()
    wall = raw["bracket_wall_m"]
    X_SB = inspector.GetPoseInFrame(g).GetAsMatrix4()
    outer = trimesh.creation.box(extents=(w, d, L), transform=X_FS @ X_SB)
    inner = trimesh.creation.box(extents=(w - 2 * wall, d - 2 * wall, L), transform=X_FS @ X_SB)
    outer.density = inner.density = raw["bracket_density_kg_m3"]
    signed = [(housing, 1.0), (outer, 1.0), (inner, -1.0)]
    mass = sum(s * m.mass for m, s in signed)
    cog = sum(s * m.mass * m.center_mass for m, s in signed) / mass
    assert p["mass"] == pytest.approx(mass, abs=1e-8)
    np.testing.assert_allclose(p["cog"], cog, rtol=0, atol=1e-9)
    at_cog = np.eye(4)
    at_cog[:3, 3] = cog
    I = sum(s * m.moment_inertia_frame(at_cog) for m, s in signed)
    want = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    np.testing.assert_allclose(p["inertia"], want, rtol=0, atol=1e-11)
    doc = json.loads((planned / "plan.json").read_text())
    np.testing.assert_allclose(p["inertia"], doc["program"]["payload"]["inertia_kgm2"], rtol=0, atol=1e-11)


def _payload_line(lines: list[str]) -> int:
    return _index(lines, r"^  set_target_payload\(")


def _old_set_payload(lines: list[str]) -> int:
    """The deprecated call vpdrake wrote before: set_payload(m, cog), no inertia."""
    i = _payload_line(lines)
    lines[i] = re.sub(r"^  set_target_payload\((.*), \[[^\]]*\]\)$", r"  set_payload(\1)", lines[i])
    assert lines[i].startswith("  set_payload(") and lines[i].endswith("])")
    return i


def _changed_inertia(lines: list[str]) -> int:
    """Ixy (the fourth inertia value) off by 1e-6 kg m^2."""
    i = _payload_line(lines)
    head, inertia = lines[i].rsplit("[", 1)
    values = inertia.rstrip("])").split(", ")
    values[3] = f"{float(values[3]) + 1e-6:.12f}"
    lines[i] = f"{head}[{', '.join(values)}])"
    return i


def _dropped_inertia(lines: list[str]) -> int:
    """set_target_payload(m, cog): the controller's zero inertia instead of plan.json's."""
    i = _payload_line(lines)
    lines[i] = re.sub(r", \[[^\]]*\]\)$", ")", lines[i])
    return i


def _second_payload(lines: list[str]) -> int:
    i = _payload_line(lines)
    j = _index(lines, r"# view 0$") + 1
    lines.insert(j, lines[i])
    return j


PAYLOAD_EDITS = {
    "set_payload": (_old_set_payload, "set_payload is deprecated"),
    "changed inertia": (_changed_inertia, "inertia Ixy = "),
    "inertia dropped": (_dropped_inertia, "with no other arguments"),
    "second set_target_payload after a move": (_second_payload, "set_target_payload must appear once before the "
                                                                "first movej"),
}


@pytest.mark.parametrize("name", list(PAYLOAD_EDITS))
def test_payload_edits_fail_naming_the_line(planned: Path, name: str) -> None:
    """set_payload, a changed or missing inertia, a second payload call: 'tcp and payload' fails (and the text)."""
    from vpdrake.cell.config import cell_config_from_dict
    from vpdrake.controllers import load_controller

    edit, says = PAYLOAD_EDITS[name]
    text = (planned / "plan.json").read_text()
    doc = json.loads(text)
    lines = _lines(planned)
    i = edit(lines)
    data = ("\n".join(lines) + "\n").encode()
    checks, run = load_controller("urscript").read_program({"program.script": data}, doc, text,
                                                          cell_config_from_dict(doc["cell"]))
    by = {c.name: c for c in checks}
    assert run is None and not by["program text"].ok and f"line {i + 1} " in by["program text"].detail
    assert not by["tcp and payload"].ok and says in by["tcp and payload"].detail, by["tcp and payload"].detail
    if name != "second set_target_payload after a move":
        assert by["tcp and payload"].detail.startswith(f"line {i + 1}: "), by["tcp and payload"].detail


def test_an_older_plan_json_without_inertia_still_reads(planned: Path) -> None:
    """A folder planned before the inertia was recorded (plan.json without inertia_kgm2, set_payload in the program):
    the program is regenerated with a zero inertia, so verify fails its text and payload checks, naming the line,
    and raises nothing."""
    from vpdrake.cell.config import cell_config_from_dict
    from vpdrake.controllers import load_controller

    doc = json.loads((planned / "plan.json").read_text())
    del doc["program"]["payload"]["inertia_kgm2"]
    text = json.dumps(doc, indent=2)
    lines = _lines(planned)
    i = _old_set_payload(lines)
    urscript = load_controller("urscript")
    assert "[0.000000000000, 0.000000000000, 0.000000000000, 0.000000000000, 0.000000000000, 0.000000000000])" in \
        urscript.program_texts(doc, text, 1.0)["program.script"]
    checks, run = urscript.read_program({"program.script": ("\n".join(lines) + "\n").encode()}, doc, text,
                                        cell_config_from_dict(doc["cell"]))
    by = {c.name: c for c in checks}
    assert run is None and not by["program text"].ok and by["tcp and payload"].detail.startswith(f"line {i + 1}: ")
    assert all(c.ok for c in checks if c.name not in ("program text", "statements", "tcp and payload"))
