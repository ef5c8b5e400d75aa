"""The optional extras: a command whose extra is missing refuses in one line before any work, and the
extras' module lists match pyproject.toml's optional dependencies (read by the installed metadata)."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from vpdrake.util.extras import EXTRA_MODULES

REPO = Path(__file__).resolve().parents[1]


def _without(modules: tuple[str, ...], code: str) -> subprocess.CompletedProcess:
    """Run `code` in a fresh Python where `modules` cannot be imported (a None in sys.modules: `import`
    raises ModuleNotFoundError and importlib.util.find_spec answers None, as for an absent package)."""
    hide = "".join(f"sys.modules[{m!r}] = None\n" for m in modules)
    return subprocess.run([sys.executable, "-c", f"import sys\n{hide}{code}"], capture_output=True, text=True,
                          timeout=120, cwd=REPO)


def _cli_without(modules: tuple[str, ...], *args: str) -> subprocess.CompletedProcess:
    return _without(modules, f"from vpdrake.cli.main import main\nsys.exit(main({list(args)!r}))")


@pytest.mark.parametrize("args, extra, hidden", [
    (("train", "rl_discrete"), "rl", ("torch",)),
    (("evaluate", "rl_discrete"), "rl", ("stable_baselines3",)),
    (("plan", "flange", "--planner", "generalist"), "rl", ("gymnasium", "torch")),
    (("plan", "flange", "--ray"), "ray", ("ray",)),
])
def test_a_command_without_its_extra_says_which_to_install_in_one_line(args, extra, hidden, tmp_path):
    r = _cli_without(hidden, *args, *(("--out", str(tmp_path / "out")) if args[0] == "plan" else ()))
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"pip install 'vpdrake[{extra}]'" in lines[0] and all(m in lines[0] for m in hidden), lines[0]
    assert not (tmp_path / "out").exists()  # refused before any work


def test_import_vpdrake_and_a_classical_command_need_no_extra():
    every = tuple(m for mods in EXTRA_MODULES.values() for m in mods)
    r = _without(every, "import vpdrake\nfrom vpdrake.cli.main import main\nsys.exit(main(['workpieces']))")
    assert r.returncode == 0, r.stderr
    assert "flange" in r.stdout


def _import_names(distribution: str) -> set[str]:
    """The top-level modules an installed distribution provides, from its RECORD (not from vpdrake): its
    top folders with an __init__.py, and top-level .py / extension files."""
    names = set()
    for f in importlib.metadata.distribution(distribution).files or ():
        top = f.parts[0]
        if len(f.parts) > 1 and f.parts[-1] == "__init__.py" and not top.endswith((".dist-info", ".data")):
            names.add(top)
        elif len(f.parts) == 1 and top.endswith((".py", ".so")):
            names.add(top.split(".", 1)[0])
    return {n for n in names if not n.startswith("_")}


def test_each_extra_lists_the_modules_of_pyproject_optional_dependencies():
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for extra, modules in EXTRA_MODULES.items():
        dists = [re.split(r"[<>=!~;\[ ]", req, maxsplit=1)[0] for req in extras[extra]]
        provided = set().union(*(_import_names(d) for d in dists))
        assert set(modules) <= provided, (extra, sorted(provided))
        # every distribution of the extra is represented by at least one checked module
        assert all(_import_names(d) & set(modules) for d in dists), (extra, dists)
    assert set(EXTRA_MODULES) == set(extras) - {"test", "all"}
