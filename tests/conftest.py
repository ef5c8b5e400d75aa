"""Shared fixtures: a per-session cache folder so tests never read a user's cache, and the few things several
test files build the same way (a flange plan, a tiny trained policy, a reference box STL, a Drake FK plant of
the UR10e).

The suite runs with `pytest -n 2 --dist loadfile`: a session fixture is built once per worker process, and
only where a test file asks for it. Tests must not modify what these fixtures return: copy a folder first.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from plan_folder import EVIL_NAME, run_vpdrake

REPO = Path(__file__).resolve().parents[1]
UR10E_URDF = REPO / "models" / "ur10e" / "ur10e.urdf"   # the bundled default arm, read directly
REFERENCE_BOX_M = (0.12, 0.08, 0.05)   # the reference STL: a small box, quick to sample and render


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    os.environ["VPDRAKE_CACHE"] = str(tmp_path_factory.mktemp("vpdrake_cache"))
    yield


@pytest.fixture(scope="session")
def flange_plan(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """(folder, the CLI's result) of `vpdrake plan <the flange copied under EVIL_NAME.obj> --views 4 --time-limit 5`:
    plan.json, program.script, poses.csv, log.mcap, report.png. Read only: copy it before editing."""
    import shutil

    from vpdrake.util.folders import WORKPIECES_DIR

    tmp = tmp_path_factory.mktemp("flange_plan")
    part = tmp / f"{EVIL_NAME}.obj"
    shutil.copy(WORKPIECES_DIR / "flange.obj", part)
    out = tmp / "out"
    r = run_vpdrake("plan", str(part), "--views", "4", "--time-limit", "5", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out, r


@pytest.fixture(scope="session")
def tiny_policy(tmp_path_factory) -> Path:
    """A tiny tabular Q-learning run on the flange (3 views, 40 episodes, 4 seed-square candidates x 2 yaws):
    the run folder, with model.zip, config.yaml and the rollout's plan.json. Read only."""
    import yaml

    tmp = tmp_path_factory.mktemp("tiny_policy")
    cfg = tmp / "policy.yaml"
    cfg.write_text(yaml.safe_dump({
        "name": "policy", "algorithm": "qlearning", "workpiece": "flange", "budget": 3, "episodes": 40,
        "candidates": {"set": "seed-square", "step_x": 0.15, "step_y": 0.15, "z_offsets": [0.42],
                       "yaws_deg": [45.0, 225.0]}, "hyperparameters": {"epsilon_decay": 0.95}}))
    run = tmp / "run"
    r = run_vpdrake("train", str(cfg), "--out", str(run))
    assert r.returncode == 0, r.stderr
    return run


@pytest.fixture(scope="session")
def reference_stl(tmp_path_factory) -> dict[str, Path]:
    """The reference box (REFERENCE_BOX_M, centred on its origin) as STL files: {"m": in metres, "mm": in mm}."""
    import trimesh

    d = tmp_path_factory.mktemp("reference_stl")
    files = {"m": d / "box_m.stl", "mm": d / "box_mm.stl"}
    trimesh.creation.box(REFERENCE_BOX_M).export(files["m"])
    trimesh.creation.box(np.array(REFERENCE_BOX_M) * 1000).export(files["mm"])
    return files


class DrakeArm:
    """The UR10e URDF in a Drake MultibodyPlant with its SceneGraph, base_link welded to world at identity."""

    def __init__(self, urdf: Path = UR10E_URDF) -> None:
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        Parser(self.plant).AddModels(str(urdf))
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName("base_link"))
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)

    def X_B(self, q, frame: str = "tool0") -> np.ndarray:
        """Pose (4,4) of `frame` in base_link at joints q (6,), by Drake's own kinematics."""
        self.plant.SetPositions(self.plant_context, np.asarray(q, dtype=float))
        return self.plant.CalcRelativeTransform(self.plant_context, self.plant.world_frame(),
                                                self.plant.GetFrameByName(frame)).GetAsMatrix4()


@pytest.fixture(scope="session")
def ur10e_drake() -> DrakeArm:
    """One Drake FK plant of the UR10e per worker (tests pose it with set positions; nothing else changes it)."""
    return DrakeArm()
