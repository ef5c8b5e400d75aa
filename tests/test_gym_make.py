"""Gymnasium by name: ids registered by `import vpdrake`, envs built from a part's name or mesh file,
masks through wrappers, the named observation slices, and the README's SB3 examples as written."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import trimesh
from gymnasium.utils.env_checker import check_env
from independent_checks import raycast_seen, ur10e_arm
from raycast import raycast_coverage
from sb3_contrib.common.maskable.utils import get_action_masks

import vpdrake  # noqa: F401  (registers the ids)
from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.rl.envs import by_name
from vpdrake.util.errors import VpdrakeError
from vpdrake.views.reachability import ReachabilityChecker

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def discrete():
    return gym.make("vpdrake/DiscreteViews-v0", workpiece="flange", budget=4)


@pytest.fixture(scope="module")
def part_mm(reference_stl) -> Path:
    """conftest's reference box, written in millimetres."""
    return reference_stl["mm"]


def test_import_vpdrake_registers_the_ids_without_importing_the_rl_wing_torch_or_drake():
    code = ("import json, sys\n"
            "import vpdrake, gymnasium\n"
            "print(json.dumps([sorted(m for m in ('vpdrake.rl', 'torch', 'pydrake') if m in sys.modules), "
            "sorted(k for k in gymnasium.registry if k.startswith('vpdrake/'))]))\n")
    ids = sorted(["vpdrake/DiscreteViews-v0", "vpdrake/ContinuousViews-v0"])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert json.loads(out.stdout) == [[], ids]


def test_the_module_prefixed_id_imports_vpdrake_itself(discrete):
    """What a subprocess vector env's worker needs: `gym.make("vpdrake:...")` in a fresh interpreter."""
    code = ("import gymnasium, sys\n"
            "assert 'vpdrake' not in sys.modules\n"
            "env = gymnasium.make('vpdrake:vpdrake/DiscreteViews-v0', workpiece='flange', budget=4)\n"
            "print(type(env.unwrapped).__name__, env.action_space.n)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["DiscreteViewEnv", str(discrete.action_space.n)]


def test_discrete_by_name_passes_check_env(discrete):
    check_env(discrete.unwrapped, skip_render_check=True)
    a, _ = discrete.reset(seed=7)
    b, _ = discrete.reset(seed=7)
    assert np.array_equal(a, b) and discrete.observation_space.contains(a)


def test_masks_reach_through_the_wrappers_and_match_a_fresh_reachability_check(discrete):
    env = discrete.unwrapped
    discrete.reset(seed=0)
    mask = get_action_masks(discrete)
    assert np.array_equal(mask, discrete.get_wrapper_attr("action_masks")())
    # Independently of the env's pool: check every candidate pose again with a new checker.
    checker = ReachabilityChecker(CellConfig(noise=False), load_workpiece("flange"), load_sensor_spec())
    assert np.array_equal(mask, [checker.check(X).reachable for X in env.poses])
    a = int(np.flatnonzero(mask)[0])
    discrete.step(a)
    after = get_action_masks(discrete)
    assert not after[a] and after.sum() == mask.sum() - 1


def test_the_observation_layout_names_what_each_slice_holds(discrete):
    env = discrete.unwrapped
    layout = env.observation_layout
    assert sum(s.stop - s.start for s in layout.values()) == env.observation_space.shape[0]
    discrete.reset(seed=0)
    order = np.flatnonzero(discrete.get_wrapper_attr("action_masks")())[[0, 3]]
    total = 0.0
    for t, a in enumerate(order, start=1):
        obs, reward, _, _, info = discrete.step(int(a))
        total += reward
        X = env.poses[a]
        lo, hi = load_workpiece("flange").mesh_in_world().bounds
        expected_position = np.clip((X[:3, 3] - (lo + hi) / 2) / ((hi - lo) / 2), -5, 5) / 5
        # float32 observations: to its rounding
        np.testing.assert_allclose(obs[layout["view_position"]], expected_position, atol=1e-6)
        np.testing.assert_allclose(obs[layout["view_axis_z"]], X[:3, 2], atol=1e-6)
        np.testing.assert_allclose(obs[layout["view_axis_x"]], X[:3, 0], atol=1e-6)
        assert obs[layout["last_gain"]][0] == pytest.approx(reward)
        assert obs[layout["coverage"]][0] == pytest.approx(info["coverage"]) == pytest.approx(total)
        assert obs[layout["budget_used"]][0] == pytest.approx(t / env.budget)
    # Region coverage, weighted by each region's inspectable samples, adds up to the coverage.
    s = by_name._prepared("flange", "m", None, "seed-square", "robot", 0).engine.samples
    weights = np.bincount(s.region[s.inspectable & (s.region >= 0)], minlength=s.num_regions)
    regions = obs[layout["region_coverage"]]
    assert len(regions) == s.num_regions
    assert (weights * regions).sum() / weights.sum() == pytest.approx(info["coverage"], rel=1e-6)


def test_coverage_by_name_agrees_with_an_independent_ray_caster(discrete):
    """The env's every reward against trimesh rays from its samples, the arm in the way (the URDF's shapes at
    a fresh checker's IK, posed by the tests' own Drake plant: tests/independent_checks.py); its coverage
    against tests/raycast.py's own samples (no robot); the engine measuring the views afresh as the route."""
    env = discrete.unwrapped
    discrete.reset(seed=0)
    views = np.flatnonzero(discrete.get_wrapper_attr("action_masks")())[[1, 2, 5]]
    rewards = []
    for a in views:
        _, r, _, _, info = discrete.step(int(a))
        rewards.append(r)
    prep = by_name._prepared("flange", "m", None, "seed-square", "robot", 0)
    config = CellConfig(noise=False)
    checker = ReachabilityChecker(config, load_workpiece("flange"), load_sensor_spec())
    s = prep.engine.samples
    qs = [checker.check(env.poses[a]).q for a in views]
    arm = ur10e_arm(tuple(config.robot_base_xyzrpy))
    seen = raycast_seen(prep.engine.workpiece.mesh_in_world(), s.points, s.normals, env.poses[views],
                        prep.engine.spec.to_dict(), arms=[arm.at(q) for q in qs])
    gains = np.diff((np.logical_or.accumulate(seen, axis=0) & s.inspectable) @ s.areas, prepend=0.0) / s.inspectable_area
    assert gains.sum() > 0.1   # the first of these views sees nothing of the part, the others do
    np.testing.assert_allclose(rewards, gains, atol=0.003)
    covered = np.zeros(len(s), dtype=bool)
    for a, q in zip(views, qs):
        covered |= prep.engine.measure(env.poses[a], q)
    assert info["coverage"] == pytest.approx(s.areas[covered & s.inspectable].sum() / s.inspectable_area, rel=1e-9)
    # From the ray caster's own samples: rays against the mesh alone (the robot can only hide), as a fraction of
    # the whole mesh area, within the suite's tolerance for that ray caster.
    whole = info["coverage"] * s.inspectable_area / s.areas.sum()
    independent = raycast_coverage(prep.engine.workpiece.mesh_in_world(), env.poses[views], prep.engine.spec.to_dict())
    assert whole == pytest.approx(independent, abs=0.015)


def test_a_second_make_reuses_the_prepared_candidates(discrete):
    hits = by_name._prepared.cache_info().hits
    again = gym.make("vpdrake/DiscreteViews-v0", workpiece="flange", budget=6)
    assert by_name._prepared.cache_info().hits == hits + 1
    assert again.unwrapped.budget == 6 and again.unwrapped.poses is not None


def test_continuous_by_name_from_a_mm_file(part_mm):
    env = gym.make("vpdrake/ContinuousViews-v0", workpiece=str(part_mm), units="mm")
    check_env(env.unwrapped, skip_render_check=True)
    wp = env.unwrapped.engine.workpiece
    np.testing.assert_allclose(wp.mesh.extents, trimesh.load(part_mm).extents / 1000, atol=1e-12)
    np.testing.assert_allclose(wp.mesh.extents, [0.12, 0.08, 0.05], atol=1e-12)
    layout = env.unwrapped.observation_layout
    assert list(layout) == ["action", "last_gain", "coverage", "region_coverage", "budget_used"]
    env.reset(seed=0)
    action = np.array([0.2, -0.3], dtype=np.float32)
    obs, reward, _, _, info = env.step(action)
    np.testing.assert_allclose(obs[layout["action"]], action, atol=1e-6)
    assert obs[layout["coverage"]][0] == pytest.approx(info["coverage"])
    assert info["reachable"] and obs[layout["last_gain"]][0] == pytest.approx(reward) and reward > 0.05
    assert obs[layout["budget_used"]][0] == pytest.approx(1 / 3)
    # The reward is what the tests' own ray caster sees of the box from that view, the arm in the way.
    e, X = env.unwrapped.engine, env.unwrapped.pose_of(action)
    s = e.samples
    arm = ur10e_arm(tuple(e.config.robot_base_xyzrpy)).at(env.unwrapped.checker.check(X).q)
    seen = raycast_seen(e.workpiece.mesh_in_world(), s.points, s.normals, [X], e.spec.to_dict(), arms=[arm])[0]
    assert reward == pytest.approx(s.areas[seen & s.inspectable].sum() / s.inspectable_area, abs=0.005)


def test_unknown_names_are_one_line_errors(part_mm):
    with pytest.raises(VpdrakeError, match="unknown workpiece"):
        gym.make("vpdrake/DiscreteViews-v0", workpiece="no-such-part")
    with pytest.raises(VpdrakeError, match="candidates 'grid' is not one of"):
        gym.make("vpdrake/DiscreteViews-v0", workpiece="flange", candidates="grid")
    with pytest.raises(VpdrakeError, match="setting 'sim' is not one of"):
        gym.make("vpdrake/ContinuousViews-v0", workpiece=str(part_mm), units="mm", setting="sim")


def readme_examples() -> list[str]:
    """The README's Python blocks that make a vpdrake environment."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    return [b for b in blocks if "gym.make(" in b]


def test_the_readme_has_both_sb3_examples():
    examples = readme_examples()
    assert any("MaskablePPO" in b and "DiscreteViews" in b for b in examples)
    assert any("SAC" in b and "ContinuousViews" in b and "path/to/part.stl" in b for b in examples)


@pytest.mark.parametrize("index", [0, 1])
def test_the_readme_sb3_examples_run_as_written(index, tmp_path, part_mm):
    """Each example as written, but learning for 256 steps, in a folder holding path/to/part.stl."""
    code = readme_examples()[index]
    short, n = re.subn(r"\.learn\([\d_]+\)", ".learn(256)", code)
    assert n == 1, "each example trains once"
    (tmp_path / "path" / "to").mkdir(parents=True)
    (tmp_path / "path" / "to" / "part.stl").write_bytes(part_mm.read_bytes())
    r = subprocess.run([sys.executable, "-c", short], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    coverage = float(re.search(r"coverage ([0-9.]+)", r.stdout).group(1))
    assert 0 < coverage <= 1
