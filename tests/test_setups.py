"""Setups: a plate needs its flip to be measured whole, by brute force over its stable poses; the union of a
multi-setup plan against the independent ray caster in the part frame; a sample seen twice counts once;
a setup that cannot be placed is refused with its reason; setups.yaml entries."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import trimesh
import yaml

from raycast import raycast_coverage
from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.setups import candidate_setups, load_setups_file
from vpdrake.planning.time_budget import TimeBudget
from vpdrake.setups.multi import part_samples, placed_samples, plan_setups
from vpdrake.util.errors import VpdrakeError

TOP = CellConfig().table.top_z
PLATE = (0.30, 0.20, 0.03)  # m


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    path = tmp_path_factory.mktemp("plate") / "plate.obj"
    trimesh.creation.box(PLATE).export(path)
    return load_workpiece(path, pose=(1.25, -0.6, TOP + PLATE[2] / 2, 0, 0, 0), table_z=TOP)


@pytest.fixture(scope="module")
def plate_plan(plate):
    return plan_setups(CellConfig(), plate, load_sensor_spec(), candidate_setups(plate, TOP, 3),
                       budget=TimeBudget(5.0))


def test_stable_setups_rest_on_distinct_faces_of_the_table(plate):
    setups = candidate_setups(plate, TOP, 3)
    assert setups[0].source == "as given"
    # trimesh's most likely resting faces of a plate are its two large faces: the flip comes second.
    assert np.allclose(setups[1].down_P, [0, 0, 1], atol=1e-9)
    for s in setups:
        v = plate.mesh.vertices @ s.X_WP[:3, :3].T + s.X_WP[:3, 3]
        assert v[:, 2].min() == pytest.approx(TOP, abs=1e-9)           # resting on the table top
    downs = [s.down_P for s in setups]
    assert all(a @ b < np.cos(np.radians(30)) or i == j for i, a in enumerate(downs) for j, b in enumerate(downs))


def test_a_plate_needs_its_flip_and_no_single_setup_would_do(plate, plate_plan):
    """Brute force over its stable poses: the part as given hides its bottom (a third of its area is one large
    face); every single setup's reachable area is below the target; the plan takes two setups and reaches it."""
    weights = part_samples(plate).areas
    large_face = PLATE[0] * PLATE[1] / plate.mesh.area
    assert large_face > 0.3
    assert len(plate_plan.setups) == 2
    assert plate_plan.setups[0].setup.source == "as given"
    assert np.allclose(plate_plan.setups[1].setup.down_P, [0, 0, 1], atol=1e-9)    # the flip
    for sp in plate_plan.setups:
        reach = sp.plan.prepared.basis.reachable
        assert weights[reach].sum() / weights.sum() < 0.95 * plate_plan.coverage["reachable_union"]
    assert plate_plan.coverage["whole_surface"] >= 0.95 * plate_plan.coverage["geometric_limit"] - 1e-9


def test_the_union_is_the_ray_casters_in_the_part_frame_and_counts_a_sample_once(plate, plate_plan):
    spec = load_sensor_spec()
    # Every setup's views brought into the part frame: one scene, no table, no robot, trimesh's rays.
    X_PS = [np.linalg.inv(sp.setup.X_WP) @ v.X_WS for sp in plate_plan.setups for v in sp.plan.views]
    independent = raycast_coverage(plate.mesh, np.array(X_PS), spec.to_dict())
    assert plate_plan.coverage["whole_surface"] == pytest.approx(independent, abs=0.02)
    weights = part_samples(plate).areas
    masks = [sp.plan.covered for sp in plate_plan.setups]
    union = weights[masks[0] | masks[1]].sum() / weights.sum()
    assert plate_plan.coverage["whole_surface"] == pytest.approx(union, abs=1e-12)


def test_a_sample_seen_in_two_setups_counts_once(plate_plan):
    """The same setup's pool twice side by side (every sample seen in both): the union covers what one covers,
    and a set cover over it needs no more views than over one."""
    import scipy.sparse as sp

    from vpdrake.planning.selection import plan_views
    from vpdrake.setups.multi import _coverable, _union

    prep = plate_plan.setups[0].plan.prepared
    M, owner = _union([prep, prep])
    w = prep.engine.samples.areas
    one = _coverable(prep.pool_matrix, np.arange(prep.pool_matrix.shape[1]), w)
    assert _coverable(M, np.arange(M.shape[1]), w) == pytest.approx(one, rel=1e-12)
    assert np.array_equal(owner, np.repeat([0, 1], prep.pool_matrix.shape[1]))
    twice = plan_views(M, w, target_fraction=0.9, planner="greedy")
    once = plan_views(sp.csc_matrix(prep.pool_matrix), w, target_fraction=0.9, planner="greedy")
    assert len(twice.views) == len(once.views) and twice.covered_area == pytest.approx(once.covered_area)


def test_part_frame_samples_placed_in_a_setup_match_the_placed_mesh(plate):
    samples_P = part_samples(plate)
    s = candidate_setups(plate, TOP, 3)[1]
    placed = placed_samples(samples_P, s.X_WP, TOP)
    mesh_W = plate.mesh.copy().apply_transform(s.X_WP)
    _, dist, _ = trimesh.proximity.closest_point(mesh_W, placed.points[::50])
    assert dist.max() < 1e-9
    # The face on the table (the plate's top, flipped) is not inspectable; nothing else is left out.
    on_table = np.isclose(placed.points[:, 2], TOP, atol=1e-6) & (placed.normals[:, 2] < -0.9)
    assert np.array_equal(~placed.inspectable, on_table)
    assert (~placed.inspectable).sum() == pytest.approx(len(placed) * PLATE[0] * PLATE[1] / plate.mesh.area, rel=0.02)


def test_a_setup_that_cannot_be_placed_is_refused_with_its_reason(plate, tmp_path):
    bad = tmp_path / "setups.yaml"
    rows = [({"pose": [1.25, -0.6, TOP - 0.05, 0, 0, 0]}, "below the table top"),     # 5 cm into the table
            ({"pose": [2.25, -0.6, TOP + 0.015, 0, 0, 0]}, "overhangs the table's edge"),
            ({"pose": [0.55, -0.6, TOP + 0.015, 0, 0, 0]}, "with the robot at home")]      # on the robot's base
    for entry, reason in rows:
        bad.write_text(yaml.safe_dump([{"pose": [1.25, -0.6, TOP + 0.015, 0, 0, 0]}, entry]))
        setups = load_setups_file(bad, plate, TOP)
        with pytest.raises(VpdrakeError, match=rf"setup 2 .* cannot be placed: .*{reason}"):
            plan_setups(CellConfig(), plate, load_sensor_spec(), setups, strict=True, search_yaw=False)


@pytest.mark.parametrize("entry,says", [({"flip": "z"}, "flip about x or y"), ({"pose": [1, 2]}, "pose"),
                                        ({"matrix": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
                                         "rigid 4x4"), ({"pose": [0] * 6, "flip": "x"}, "exactly one")])
def test_bad_setups_file_entries_are_one_line(plate, tmp_path, entry, says):
    path = tmp_path / "setups.yaml"
    path.write_text(yaml.safe_dump([entry]))
    with pytest.raises(VpdrakeError, match=says) as e:
        load_setups_file(path, plate, TOP)
    assert "\n" not in str(e.value) and "entry 1" in str(e.value)


def test_a_flip_entry_turns_the_part_over_on_the_table(plate, tmp_path):
    path = tmp_path / "setups.yaml"
    path.write_text(yaml.safe_dump([{"flip": "x", "yaw_deg": 90}]))
    (s,) = load_setups_file(path, plate, TOP)
    R = s.X_WP[:3, :3]
    assert np.allclose(R @ [0, 0, 1], [0, 0, -1], atol=1e-12)      # the part's +z now points down
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)       # its x turned 90 degrees about the vertical


def test_plan_cli_refuses_a_bad_setups_value(tmp_path):
    r = subprocess.run([sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())",
                        "plan", "flange", "--setups", "many", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--setups 'many'" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_auto_aims_at_the_geometric_limit_and_prepares_only_what_it_needs(plate):
    """--setups auto's target: 0.95 of the geometric limit, met by the replayed views of the fewest setups; against
    brute force over the prepared setups' pools (every subset's union)."""
    import itertools

    mplan = plan_setups(CellConfig(), plate, load_sensor_spec(), candidate_setups(plate, TOP, 3),
                        budget=TimeBudget(5.0), target_of="geometric_limit")
    c = mplan.coverage
    assert mplan.target_of == "geometric_limit" and mplan.target_met and mplan.target_reachable
    assert c["target"] >= 0.95 * c["geometric_limit"] - 1e-12
    assert c["whole_surface"] >= c["target"] - 1e-12
    assert len(mplan.setups) == 2 and 2 <= mplan.prepared <= mplan.considered
    # No single prepared setup's pool reaches the target (brute force over the union of each subset's columns).
    w = part_samples(plate).areas
    pools = {sp.setup.source: sp.plan.prepared for sp in mplan.setups}
    for n in (1,):
        for S in itertools.combinations(pools.values(), n):
            rows = np.unique(np.concatenate([p.pool_matrix.indices for p in S]))
            assert w[rows].sum() / w.sum() < c["target"]


def test_auto_plan_json_and_verify_hold_the_geometric_limit_target(plate, tmp_path):
    """`vpdrake plan --setups auto` says its target in plan.json and the summary; `vpdrake verify --coverage`
    holds the union to that target's base (the geometric limit), failing a target above what was measured."""
    import json

    run = lambda *a: subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *a],  # noqa: E731
                                    capture_output=True, text=True, timeout=900)
    out = tmp_path / "auto"
    r = run("plan", str(plate.source), "--pose", "1.25", "-0.6", "1.0", "0", "0", "0", "--on-table",
            "--time-limit", "3", "--setups", "auto", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((out / "plan.json").read_text())
    c, p = doc["coverage"], doc["planner"]
    assert p["target_of"] == "geometric_limit" and p["target_met"] and p["target_reachable"]
    assert c["target"] == pytest.approx(0.95 * c["geometric_limit"], rel=1e-6) and c["whole_surface"] >= c["target"]
    assert "target 0.95 of the geometric limit" in r.stdout and ": met" in r.stdout
    assert run("verify", str(out), "--coverage", "0.95").returncode == 0
    above = min(1.0, (c["whole_surface"] + 0.02) / c["geometric_limit"])
    r = run("verify", str(out), "--coverage", f"{above:.4f}")
    assert r.returncode != 0 and "of the geometric limit" in r.stdout + r.stderr
