"""`vpdrake bench --quick`: the JSON has every key and every figure is a positive number."""

from __future__ import annotations

import json
import subprocess
import sys


def _numbers(prefix, value, out):
    if isinstance(value, dict):
        for k, v in value.items():
            _numbers(f"{prefix}.{k}", v, out)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _numbers(f"{prefix}[{i}]", v, out)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        out.append((prefix, value))
    else:
        out.append((prefix, value))


def test_bench_quick(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run([sys.executable, "-m", "vpdrake.cli.main", "bench", "--quick", "--json", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    for key in ("machine", "env_discrete_steps_per_s", "env_continuous_steps_per_s_full_res",
                "env_continuous_steps_per_s_seed_res", "env_discrete_vs_bare_drake_gym", "env_bare_drake_gym_steps_per_s",
                "env_continuous_vs_bare_render_full_res", "env_continuous_vs_bare_render_seed_res",
                "coverage_update_speedup_vs_seed_method",
                "visibility_views_per_s", "plan_seconds_default", "quality", "scaling"):
        assert key in res, key
    assert res["quality"] and res["scaling"]
    # The quality stage's plan row: the cold command's figures (the README's plan-quality table).
    row = res["quality"]["flange"]["plan"]
    assert {"views", "bound", "gap", "method", "reachable_share", "seconds", "cycle_s"} <= set(row)
    assert row["bound"] <= row["views"] and abs(row["gap"] - (row["views"] - row["bound"]) / row["views"]) < 1e-9
    values = []
    _numbers("", {k: v for k, v in res.items() if k not in ("machine", "quick", "stages")}, values)
    for name, v in values:
        if name.endswith((".workpiece", ".dqn_config", ".backend", ".bound_method", ".plan.part", ".plan.method")):
            assert isinstance(v, str)
        elif name.endswith(".gap"):
            assert 0 <= v <= 1, name
        elif name.endswith("_inspectable") and "views_for" in name and v is None:
            continue  # the cell cannot reach that much of the inspectable surface: said, not hidden
        else:
            assert isinstance(v, (int, float)) and v > 0, (name, v)
    assert res["env_discrete_steps_per_s"] > 3.0  # the seed's 3 steps/s


def test_markdown_tables_have_a_rule_and_a_cell_per_column():
    from vpdrake.util.markdown import markdown_table

    text = markdown_table(["part", "views", "gap"], [["bracket", 7, "0 %"], ["flange", 8, ""]])
    assert text == "| part | views | gap |\n|---|---|---|\n| bracket | 7 | 0 % |\n| flange | 8 |  |"
    # every line splits into the header's three cells (a renderer reads the empty one as empty)
    assert all(len(line.split("|")) == 5 for line in text.splitlines())
