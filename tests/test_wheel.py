"""The wheel: built from the sources, installed into a fresh venv, it plans from any folder.

The venv reuses the dependencies already in this one (a .pth line pointing at its site-packages,
nothing installed from an index) but not its editable vpdrake: only the wheel's copy is importable.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
import trimesh

from vpdrake.mesh.workpieces import bundled_names, default_workpiece_name

SOURCE = Path(__file__).resolve().parents[1]
# What a build needs; copied so the build's own folders (build/, *.egg-info) never land in the checkout.
BUILD_INPUTS = ("vpdrake", "models", "workpieces", "pyproject.toml", "setup.py", "MANIFEST.in", "README.md")
PROGRAM_FILES = {"plan.json", "program.script", "poses.csv", "log.mcap", "report.png"}


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: int = 120) -> str:
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"{' '.join(cmd)} failed:\n{result.stdout}\n{result.stderr}"
    return result.stdout


def _site_files(site: Path) -> dict[str, int]:
    """The installed package's files (bytecode caches aside) and their sizes."""
    return {str(p.relative_to(site)): p.stat().st_size for p in (site / "vpdrake").rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A venv holding only the wheel built from this checkout; returns the venv folder."""
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    src.mkdir()
    for name in BUILD_INPUTS:
        if (SOURCE / name).is_dir():
            shutil.copytree(SOURCE / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "_data"))
        else:
            shutil.copy2(SOURCE / name, src / name)
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(root / "dist"),
          str(src)], cwd=root)
    (wheel,) = (root / "dist").glob("vpdrake-*.whl")
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=root)
    site = venv / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    (site / "_vpdrake_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # pip comes from the dependencies' folder; --ignore-installed: the editable vpdrake there is not ours to remove.
    _run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--ignore-installed",
          str(wheel)], cwd=root)
    return venv


def test_the_wheel_plans_from_any_folder(installed, tmp_path):
    site = next(installed.glob("lib/python*/site-packages"))
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "VPDRAKE_CACHE": str(tmp_path / "cache")}
    python = str(installed / "bin" / "python")
    where = json.loads(_run([python, "-c", "import json, vpdrake, vpdrake.util.folders as f; print(json.dumps("
                             "{'package': vpdrake.__file__, 'data': str(f.DATA_ROOT), 'checkout': f.IN_CHECKOUT}))"],
                            cwd=work, env=env))
    assert Path(where["package"]).is_relative_to(site) and not where["checkout"]
    data = Path(where["data"])
    assert data == site / "vpdrake" / "_data"
    # The shipped data are the repository's files, byte for byte.
    for rel in ("ur10e/ur10e.urdf", "ensenso_n35/n35.yaml"):
        assert (data / "models" / rel).read_bytes() == (SOURCE / "models" / rel).read_bytes()
    for f in (SOURCE / "workpieces").iterdir():
        assert (data / "workpieces" / f.name).read_bytes() == f.read_bytes()
    # Every config file ships; the experiment loader lists all but the generalist's (their own schema).
    shipped = SOURCE / "vpdrake" / "rl" / "configs"
    for f in shipped.glob("*.yaml"):
        assert (site / "vpdrake" / "rl" / "configs" / f.name).read_bytes() == f.read_bytes()
    configs = _run([python, "-c", "from vpdrake.rl.experiments import bundled_configs; print(*bundled_configs())"],
                   cwd=work, env=env).split()
    assert configs == sorted(p.stem for p in shipped.glob("*.yaml") if not p.stem.startswith("generalist-")) \
        and configs
    model = SOURCE / "vpdrake" / "rl" / "models" / "generalist.zip"   # the shipped learned planner
    assert (site / "vpdrake" / "rl" / "models" / "generalist.zip").read_bytes() == model.read_bytes()

    listing = _run([str(installed / "bin" / "vpdrake"), "workpieces"], cwd=work, env=env)
    assert [line.split()[0] for line in listing.splitlines()[1:-1]] == bundled_names()
    assert f"{default_workpiece_name()} *" in listing

    before = _site_files(site)
    trimesh.creation.box((0.12, 0.08, 0.05)).export(work / "box.stl")  # small: a plan of it takes seconds
    _run([str(installed / "bin" / "vpdrake"), "plan", "box.stl", "--views", "2", "--candidates", "seed-square"],
         cwd=work, env=env, timeout=300)
    assert PROGRAM_FILES <= {p.name for p in (work / "programs" / "box").iterdir()}
    assert len(json.loads((work / "programs" / "box" / "plan.json").read_text())["views"]) == 2
    assert _site_files(site) == before  # nothing written into site-packages
    assert not (SOURCE / "programs" / "box").exists()


def test_a_missing_catalog_says_how_to_get_it_back(monkeypatch, tmp_path):
    import vpdrake.mesh.workpieces as workpieces
    from vpdrake.util.errors import VpdrakeError

    monkeypatch.setattr(workpieces, "CATALOG_PATH", tmp_path / "catalog.yaml")
    for in_checkout, fix in ((True, "python -m vpdrake.mesh.authoring"), (False, "reinstall vpdrake")):
        monkeypatch.setattr(workpieces, "IN_CHECKOUT", in_checkout)
        with pytest.raises(VpdrakeError, match="is missing") as err:
            workpieces.catalog()
        assert fix in str(err.value)
