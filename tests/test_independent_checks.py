"""The tests' own references (tests/independent_checks.py) against closed forms and trimesh, so that a test that
leans on them leans on something checked: the arm's closed-form segment tests against trimesh's rays on meshed
shapes, the per-point caster against a plate's footprint, a block's shadow and tests/raycast.py, the arm's
shapes against the URDF's XML on a Drake FK plant."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from independent_checks import ArmPose, raycast_fraction, raycast_seen, raycast_union, ur10e_arm
from raycast import raycast_coverage
from scipy.spatial.transform import Rotation

SENSOR = {"width": 1280, "height": 1024, "fx": 1044.386, "fy": 1044.386, "cx": 639.5, "cy": 511.5,
          "depth_min": 0.312, "depth_max": 0.464, "baseline": 0.1, "max_incidence_deg": 70.0}   # the N35's file


def _down(x: float, y: float, z: float) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = [x, y, z]
    return X


@pytest.mark.parametrize("kind", ["cylinder", "box"])
def test_the_arm_s_segment_tests_are_trimesh_s_rays_on_the_meshed_shape(kind):
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = Rotation.random(random_state=1).as_matrix(), [0.1, -0.2, 0.3]
    if kind == "cylinder":
        dims, mesh = np.array([0.07, 0.2]), trimesh.creation.cylinder(0.07, 0.4, sections=256)
    else:
        dims = np.array([0.05, 0.1, 0.15])
        mesh = trimesh.creation.box(2 * dims)
    mesh.apply_transform(X)
    rng = np.random.default_rng(0)
    P = rng.uniform(-0.5, 0.5, (3000, 3)) + X[:3, 3]
    P = P[~mesh.contains(P)]
    c = X[:3, 3] + [0.4, 0.3, 0.5]
    got = ArmPose([(kind, dims, X)]).blocks(P, c)
    d = c - P
    L = np.linalg.norm(d, axis=1)
    locs, ri, _ = mesh.ray.intersects_location(P, d / L[:, None], multiple_hits=False)
    expected = np.zeros(len(P), dtype=bool)
    expected[ri[np.linalg.norm(locs - P[ri], axis=1) < L[ri]]] = True
    assert 0.05 < expected.mean() < 0.5
    # A sample or two may graze the 256-sided mesh's facets where the true cylinder is round.
    assert (got ^ expected).sum() <= (2 if kind == "cylinder" else 0)


def test_a_plate_from_above_shows_its_footprint_and_the_casters_agree():
    """A 1 x 0.8 m plate 0.39 m below the sensor: the single camera's footprint is (W d / fx)(H d / fy); both
    cameras see it less one baseline's width; the per-point caster's fraction is tests/raycast.py's."""
    plate = trimesh.creation.box((1.0, 0.8, 0.01))
    X = _down(0.0, 0.0, 0.005 + 0.39)
    d = 0.39
    w, h = SENSOR["width"] * d / SENSOR["fx"], SENSOR["height"] * d / SENSOR["fy"]
    pts, faces = trimesh.sample.sample_surface_even(plate, 30_000, seed=0)
    top = plate.face_normals[faces][:, 2] > 0.99
    area_per_point = 1.0 * 0.8 / top.sum()
    for cameras, footprint in (("single", w * h), ("stereo", (w - SENSOR["baseline"]) * h)):
        seen = raycast_seen(plate, pts, plate.face_normals[faces], [X], SENSOR, cameras)[0]
        assert seen[top].sum() * area_per_point == pytest.approx(footprint, rel=0.02), cameras
        assert not seen[~top].any()
    views = [X, _down(0.2, 0.1, 0.005 + 0.42)]
    np.testing.assert_allclose(raycast_fraction(plate, views, SENSOR)[-1], raycast_coverage(plate, views, SENSOR),
                               atol=1e-12)
    seen = raycast_seen(plate, pts, plate.face_normals[faces], views, SENSOR)
    assert np.array_equal(raycast_union(plate, pts, plate.face_normals[faces], views, SENSOR), seen.any(axis=0))


def test_a_block_s_shadow_is_the_central_projection_of_its_top():
    """A 0.1 m block 0.05 m high on a plate, H = 0.4 m above the plate: the block's top hides a square of side
    a H / (H - h) of the plate (its own footprint included), from the single camera."""
    a, h, H = 0.1, 0.05, 0.40
    plate = trimesh.creation.box((0.6, 0.5, 0.01))
    block = trimesh.creation.box((a, a, h))
    block.apply_translation([0, 0, 0.005 + h / 2])
    part = trimesh.util.concatenate([plate, block])
    pts, faces = trimesh.sample.sample_surface_even(plate, 30_000, seed=1)
    top = (plate.face_normals[faces][:, 2] > 0.99)
    pts, nrm = pts[top], plate.face_normals[faces][top]
    X = _down(0.0, 0.0, 0.005 + H)
    seen = raycast_seen(part, pts, nrm, [X], SENSOR, "single")[0]
    free = raycast_seen(plate, pts, nrm, [X], SENSOR, "single")[0]
    per_point = 0.6 * 0.5 / len(pts)
    assert (free & ~seen).sum() * per_point == pytest.approx((a * H / (H - h)) ** 2, rel=0.03)
    assert not (seen & ~free).any()


def _urdf_visuals() -> dict[str, list[tuple[str, np.ndarray, np.ndarray]]]:
    """Per link of the UR10e URDF, read as XML: (kind, ArmPose's dims, X_link_visual) of each visual."""
    import xml.etree.ElementTree as ET

    from conftest import UR10E_URDF

    out: dict[str, list] = {}
    for link in ET.parse(UR10E_URDF).getroot().iter("link"):
        for vis in link.findall("visual"):
            o = vis.find("origin")
            X = np.eye(4)
            X[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
            X[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in o.get("rpy", "0 0 0").split()]).as_matrix()
            g = vis.find("geometry")[0]
            if g.tag == "cylinder":
                shape = ("cylinder", np.array([float(g.get("radius")), float(g.get("length")) / 2]))
            else:
                assert g.tag == "box", g.tag
                shape = ("box", np.array([float(v) for v in g.get("size").split()]) / 2)
            out.setdefault(link.get("name"), []).append((*shape, X))
    return out


def test_the_arm_s_shapes_are_the_urdf_s_visuals_on_drake_s_forward_kinematics(ur10e_drake):
    """At random joints, every shape is one of its link's visuals as the URDF's XML (read here) gives it (kind,
    size, origin), carried by that link as the session's Drake FK plant (another instance) poses it, with the
    base moved as given; every visual of the URDF is there once."""
    from pydrake.math import RigidTransform, RollPitchYaw

    base = (0.5, -0.6, 1.02, 0.0, 0.0, 0.4)
    X_WB = RigidTransform(RollPitchYaw(*base[3:]), list(base[:3])).GetAsMatrix4()
    arm = ur10e_arm(base)
    visuals = _urdf_visuals()
    assert len(arm.bodies) == sum(len(v) for v in visuals.values()) >= 10
    for q in np.random.default_rng(2).uniform(-np.pi, np.pi, (3, 6)):
        left = {k: list(v) for k, v in visuals.items()}
        for body, (kind, dims, X_WG) in zip(arm.bodies, arm.at(q).shapes):
            X_link = np.linalg.inv(X_WB @ ur10e_drake.X_B(q, body)) @ X_WG
            match = [i for i, (k, d, X) in enumerate(left[body])
                     if k == kind and np.allclose(d, dims, atol=1e-12) and np.allclose(X, X_link, atol=1e-9)]
            assert len(match) == 1, (body, kind, dims, X_link)
            left[body].pop(match[0])
        assert not any(left.values())
