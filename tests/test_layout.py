"""The package reads as the pipeline: no loose top-level modules, no import cycles, a plan path free of the RL stack."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import vpdrake

PACKAGE = Path(vpdrake.__file__).resolve().parent
# What a classical plan must not load. Gymnasium is not among them: `import vpdrake` registers its env ids
# wherever it is installed (vpdrake.util.gym_ids; the registration imports no env, torch or Drake).
RL_STACK = ("vpdrake.rl", "torch", "stable_baselines3", "sb3_contrib", "tensorboard")
# A module past this many lines must say in its docstring why ("Long because ..."). 400 would be the
# round limit, but several modules are past it today (the largest, planning/verification.py, ~480 lines)
# and none says why: the limit is the largest module rounded up to the next 50, so that it binds the
# module nearest to it (a few more lines there fail the test); and
# test_the_long_module_limit_stays_near_the_largest_module keeps it there as modules shrink.
LONG_MODULE_LINES = 450
LIMIT_STEP = 50


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """vpdrake modules a file imports (at module level only, or anywhere)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vpdrake") and node.level == 0:
            found.add(node.module)
            # `from vpdrake.x import y` may name a submodule y.
            found.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("vpdrake"))
    return found


def _graph(top_level_only: bool) -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: {i for i in _imports(p, top_level_only) if i in files and i != m} for m, p in files.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the directed graph by depth-first search, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (c := visit(n)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_no_loose_modules_at_the_top_of_the_package():
    assert sorted(p.name for p in PACKAGE.glob("*.py")) == ["__init__.py"]


def test_no_import_cycles_even_through_function_level_imports():
    # Function-level imports hide cycles from the interpreter, not from this check: every import counts,
    # except a package's __init__ importing its own submodules.
    graph = _graph(top_level_only=False)
    for m in graph:
        graph[m] = {n for n in graph[m] if not n.startswith(m + ".")}
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_cycle_check_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]


def test_only_rl_commands_and_the_policy_entry_reach_the_rl_wing():
    graph = _graph(top_level_only=False)
    core = ("vpdrake.mesh", "vpdrake.robot", "vpdrake.cell", "vpdrake.views", "vpdrake.coverage", "vpdrake.planning",
            "vpdrake.exports", "vpdrake.util")
    offenders = {m for m, deps in graph.items() if m.startswith(core) and any(d.startswith("vpdrake.rl") for d in deps)}
    assert not offenders, offenders
    # The plan CLI enters through the public functions of vpdrake.rl itself (e.g. policy_views for
    # --planner MODEL.zip), never through its modules.
    plan_rl = {i for i in _imports(PACKAGE / "cli" / "plan_cmd.py", False) if i.startswith("vpdrake.rl")}
    assert "vpdrake.rl.policy_views" in plan_rl
    assert all(i == "vpdrake.rl" or i.count(".") == 2 and hasattr(__import__("vpdrake.rl").rl, i.rsplit(".", 1)[1])
               for i in plan_rl), plan_rl


def _long_without_reason(paths, limit: int) -> dict[Path, int]:
    """Line counts of the modules among `paths` longer than `limit` lines whose docstring has no 'Long because'."""
    found = {}
    for p in paths:
        text = p.read_text()
        n = len(text.splitlines())
        if n > limit and "Long because" not in (ast.get_docstring(ast.parse(text)) or ""):
            found[p] = n
    return found


def test_long_modules_say_why_they_are_long():
    offenders = {p.relative_to(PACKAGE).as_posix(): n
                 for p, n in _long_without_reason(PACKAGE.rglob("*.py"), LONG_MODULE_LINES).items()}
    assert not offenders, f"over {LONG_MODULE_LINES} lines with no 'Long because' in the docstring: {offenders}"


def test_the_long_module_check_flags_a_long_module_and_accepts_a_reason(tmp_path):
    """The check itself can fail: a module one line past the limit is flagged until its docstring says why."""
    body = "x = 1\n" * LONG_MODULE_LINES
    (tmp_path / "at_limit.py").write_text(body)
    (tmp_path / "too_long.py").write_text('"""A module."""\n' + body)
    (tmp_path / "says_why.py").write_text('"""A module.\n\nLong because it is a test.\n"""\n' + body)
    # The phrase in a comment or string elsewhere is not the docstring.
    (tmp_path / "not_in_doc.py").write_text('"""A module."""\n# Long because\n' + body)
    assert _long_without_reason(sorted(tmp_path.glob("*.py")), LONG_MODULE_LINES) == {
        tmp_path / "not_in_doc.py": LONG_MODULE_LINES + 2, tmp_path / "too_long.py": LONG_MODULE_LINES + 1}


def test_the_long_module_limit_stays_near_the_largest_module():
    """A limit that no module comes near checks nothing: it is at most 400, or the largest module that does not
    say why it is long, rounded up to the next LIMIT_STEP lines."""
    sizes = _long_without_reason(PACKAGE.rglob("*.py"), 0)  # every module that does not say why it is long
    assert len(sizes) > 50
    largest = max(sizes, key=sizes.get)
    tightest = max(400, -(-sizes[largest] // LIMIT_STEP) * LIMIT_STEP)
    assert LONG_MODULE_LINES <= tightest, (f"the largest module, {largest.relative_to(PACKAGE)}, has {sizes[largest]} "
                                           f"lines: lower LONG_MODULE_LINES to {tightest}")


def test_a_classical_plan_and_its_verification_load_no_rl_stack(tmp_path):
    out = tmp_path / "out"
    code = (
        "import json, sys\n"
        "from vpdrake.cli.main import main\n"
        f"rc = [main(['plan', 'flange', '--views', '2', '--planner', 'greedy', '--out', {str(out)!r}]),\n"
        f"      main(['verify', {str(out / 'program.script')!r}])]\n"
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {RL_STACK[1:]!r} or m.startswith('vpdrake.rl'))\n"
        "print(json.dumps({'rc': rc, 'bad': bad}))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["rc"] == [0, 0], r.stdout[-2000:]
    assert result["bad"] == []


def test_every_module_imports_and_every_imported_name_exists(tmp_path):
    """Each module imports in a fresh interpreter (a renamed function breaks its importers at once, not in a bench run)."""
    import subprocess
    import sys

    names = sorted(_module_name(p) for p in PACKAGE.rglob("*.py") if p.name != "__main__.py")
    code = "import importlib, sys\nfor n in sys.argv[1:]:\n    importlib.import_module(n)\n"
    r = subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
