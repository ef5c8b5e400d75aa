"""The two RL config files (experiment, generalist) are read by their typed schemas: each bad key is one line naming
the file and the key, before anything is written; every bundled config loads as written; is_generalist decides by content."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from dataclasses import asdict, fields
from pathlib import Path

import pytest
import yaml

from plan_folder import run_vpdrake
from vpdrake.rl.experiments import CONFIG_DIR, ExperimentConfig, _Candidates, bundled_configs, load_experiment
from vpdrake.rl.generalist.kind import SHIPPED_NAME, bundled_generalist_configs, is_generalist
from vpdrake.rl.generalist.training import GeneralistConfig, _plain, load_config
from vpdrake.util.errors import VpdrakeError

REPO = Path(__file__).resolve().parents[1]
SHIPPED_MODEL = REPO / "vpdrake" / "rl" / "models" / "generalist.zip"
EXPERIMENT = {"name": "small", "algorithm": "qlearning", "workpiece": "flange", "budget": 3, "episodes": 5,
              "candidates": {"set": "seed-square", "step_x": 0.15, "yaws_deg": [45.0]}}
GENERALIST = {"name": "gen", "planner": "generalist", "budgets": [3, 4]}
# (keys over EXPERIMENT, a word the one-line error must contain): every key at least once.
BAD_EXPERIMENT = [
    ({"colour": "red"}, "unknown key colour"), ({"budgte": 3}, "did you mean budget?"),
    ({"name": ""}, "name must be"), ({"algorithm": "magic"}, "algorithm must be one of"),
    ({"workpiece": 3}, "workpiece must be"), ({"budget": 0}, "budget must be a whole number in [1, 10000], got 0"),
    ({"budget": "3"}, "budget must be"), ({"episodes": 2.5}, "episodes must be"),
    ({"candidates": [1]}, "candidates must be a mapping"),
    ({"candidates": {"stepx": 0.1}}, "unknown key candidates.stepx (did you mean candidates.step_x?)"),
    ({"candidates": {"set": "hex"}}, "candidates.set must be"), ({"candidates": {"n": 0}}, "candidates.n must be"),
    ({"candidates": {"step_x": -1}}, "candidates.step_x must be"), ({"candidates": {"step_y": 0}}, "candidates.step_y"),
    ({"candidates": {"eps": "wide"}}, "candidates.eps"), ({"candidates": {"z_offsets": []}}, "candidates.z_offsets"),
    ({"candidates": {"rolls_deg": [1000]}}, "candidates.rolls_deg"),
    ({"candidates": {"pitches_deg": 255}}, "candidates.pitches_deg"),
    ({"candidates": {"yaws_deg": [".nan"]}}, "candidates.yaws_deg"),
    ({"pose_xyzrpy": [1, 2, 3]}, "pose_xyzrpy must be 6 numbers"), ({"reward": "area"}, "reward must be"),
    ({"hyperparameters": [1]}, "hyperparameters must be a mapping"), ({"description": 3}, "description must be text"),
    ({"seed_result": {"best": "high"}}, "seed_result.best must be a number"), ({"seed": -1}, "seed must be"),
    ({"env": "box"}, "env must be"), ({"env": "continuous", "free": ["x", "x"]}, "free must be"),
    ({"env": "continuous", "free": ["w"]}, "free must be"),
    ({"env": "continuous", "fixed": {"tilt": 3}}, "unknown key fixed.tilt"),
    ({"env": "continuous", "fixed": {"z": "high"}}, "fixed.z must be a number"),
    ({"env": "continuous", "fixed": {"x": 1.0}}, "fixed.x fixes x, which free lets the agent set"),
    ({"occlusion_width": 4}, "occlusion_width must be"), ({"env": "continuous", "regions": 0}, "regions must be"),
    ({"env": "continuous", "reward_growth": 0}, "reward_growth must be a number above 0"),
    ({"env": "continuous", "seeable_regions": "yes"}, "seeable_regions must be true or false"),
    ({"env": "continuous", "relative_reward": 1}, "relative_reward must be true or false"),
    ({"env": "continuous", "observe_left": None}, "observe_left must be true or false"),
    ({"regions": 8}, "regions applies to env: continuous only"), ({"observe_left": True}, "observe_left applies"),
    ({"n_envs": 0}, "n_envs must be"), ({"coverage_target": 1.5}, "coverage_target must be a number in (0, 1]"),
    ({"setting": "lab"}, "setting must be"), ({"checkpoint_every": 0}, "checkpoint_every must be"),
    ({"extends": 3}, "extends must be"), ({"extends": "seed-run99"}, "extends: no config 'seed-run99'"),
    ({"planner": "generalst"}, "planner must be 'generalist'"),
]
BAD_GENERALIST = [
    ({"colour": 1}, "unknown key colour"), ({"dataset_part": 3}, "did you mean dataset_parts?"),
    ({"name": "a\nb"}, "name must be"), ({"description": []}, "description must be text"),
    ({"planner": "ppo"}, "planner must be"), ({"dataset": ""}, "dataset must be"),
    ({"dataset_parts": 0}, "dataset_parts must be"), ({"dataset_seed": -2}, "dataset_seed must be"),
    ({"budgets": []}, "budgets must be"), ({"budgets": [0, 5]}, "budgets must be"), ({"steps": 0}, "steps must be"),
    ({"n_envs": 0}, "n_envs must be"), ({"seed": 1.5}, "seed must be"), ({"checkpoint_every": -1}, "checkpoint_every"),
    ({"cnn_channels": [8, 8, 8, 8]}, "cnn_channels must be a list of 1 to 3"), ({"features_dim": 0}, "features_dim"),
    ({"net_arch": [0]}, "net_arch must be"), ({"head": "cnn"}, "head must be one of 'mlp', 'per_action'"),
    ({"imitation_rounds": -1}, "imitation_rounds"), ({"imitation_epochs": 0}, "imitation_epochs"),
    ({"imitation_lr": 0}, "imitation_lr must be a number in (0, 1]"), ({"hyperparameters": 3}, "hyperparameters"),
]
# (file text, a word of the one-line error), each for both kinds of config.
BAD_TEXT = [("", "is empty"), ("[1, 2]\n", "is not a mapping of the keys name"), ("- a\n", "is not a mapping"),
            ("name: a\nbudget: 3\nname: b\n", "key name appears twice (line 3)"),
            ("candidates:\n  n: 1\n  n: 2\n", "key candidates.n appears twice"), ("name: [\n", "is not valid YAML"),
            ("steps: 3\n\tname: x\n", "is not valid YAML")]


def _write(tmp_path: Path, doc) -> Path:
    path = tmp_path / "config.yaml"
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return path


def _one_line(e: pytest.ExceptionInfo, path: Path, word: str) -> None:
    text = str(e.value)
    assert word in text and str(path) in text and "\n" not in text, text


def test_every_schema_key_has_a_bad_row():
    given = {k for raw, _ in BAD_EXPERIMENT for k in raw} | {f"candidates.{k}" for raw, _ in BAD_EXPERIMENT
                                                              for k in raw.get("candidates", {}) if isinstance(k, str)}
    assert {f.name for f in fields(ExperimentConfig)} | {f"candidates.{f.name}" for f in fields(_Candidates)} <= given
    assert {f.name for f in fields(GeneralistConfig)} <= {k for raw, _ in BAD_GENERALIST for k in raw}


@pytest.mark.parametrize("keys, word", BAD_EXPERIMENT, ids=[str(k)[:40] for k, _ in BAD_EXPERIMENT])
def test_a_bad_experiment_key_is_one_line_naming_it(tmp_path, keys, word):
    doc = {**EXPERIMENT, **keys}
    path = _write(tmp_path, yaml.safe_dump(doc).replace("'.nan'", ".nan"))
    with pytest.raises(VpdrakeError) as e:
        load_experiment(str(path))
    _one_line(e, path, word)


@pytest.mark.parametrize("keys, word", BAD_GENERALIST, ids=[str(k)[:40] for k, _ in BAD_GENERALIST])
def test_a_bad_generalist_key_is_one_line_naming_it(tmp_path, keys, word):
    path = _write(tmp_path, {**GENERALIST, **keys})
    with pytest.raises(VpdrakeError) as e:
        load_config(str(path))
    _one_line(e, path, word)


@pytest.mark.parametrize("text, word", BAD_TEXT, ids=[t[:20] for t, _ in BAD_TEXT])
def test_a_bad_file_is_one_line_for_both_loaders(tmp_path, text, word):
    path = _write(tmp_path, text)
    for load in (load_experiment, load_config):
        with pytest.raises(VpdrakeError) as e:
            load(str(path))
        _one_line(e, path, word)


def test_a_loop_of_extends_is_refused(tmp_path):
    (tmp_path / "a.yaml").write_text(f"extends: {tmp_path / 'b.yaml'}\nname: a\n")
    (tmp_path / "b.yaml").write_text(f"extends: {tmp_path / 'a.yaml'}\nname: b\n")
    with pytest.raises(VpdrakeError, match=r"leads back to it \(a -> b -> a\)"):
        load_experiment(str(tmp_path / "a.yaml"))


CLI_ROWS = ([(EXPERIMENT, k, w) for k, w in BAD_EXPERIMENT if "extends" not in k]
            + [(GENERALIST, k, w) for k, w in BAD_GENERALIST] + [(None, t, w) for t, w in BAD_TEXT])


def test_vpdrake_train_refuses_every_bad_file_in_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    """`vpdrake train FILE` in this process for every row: exit 2, one stderr line naming the key, no file."""
    from vpdrake.cli.main import main

    monkeypatch.chdir(tmp_path)
    for k, (base, keys, word) in enumerate(CLI_ROWS):
        path = tmp_path / f"c{k}.yaml"
        path.write_text(keys if base is None else yaml.safe_dump({**base, **keys}).replace("'.nan'", ".nan"))
        before = sorted(tmp_path.iterdir())
        rc = main(["train", str(path), "--out", str(tmp_path / "run")])
        err = capsys.readouterr().err
        assert rc == 2 and word in err and str(path) in err and len(err.strip().splitlines()) == 1, (keys, err)
        assert sorted(tmp_path.iterdir()) == before


@pytest.mark.parametrize("base, keys, word", [(EXPERIMENT, {"budgte": 3}, "did you mean budget?"),
                                              (GENERALIST, {"steps": 0}, "steps must be"),
                                              (None, "name: a\nname: b\n", "appears twice")],
                         ids=["experiment", "generalist", "duplicate"])
def test_the_cli_process_refuses_with_exit_2_and_one_line(tmp_path, base, keys, word):
    path = tmp_path / "config.yaml"
    path.write_text(keys if base is None else yaml.safe_dump({**base, **keys}))
    r = run_vpdrake("train", str(path), "--out", str(tmp_path / "run"), cwd=tmp_path, timeout=300)
    assert r.returncode == 2 and word in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr and sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]


def _same_typed(a, b) -> bool:
    """Equal, and of the same types all the way down (a list stays a list, an int an int)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_typed(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same_typed(x, y) for x, y in zip(a, b))
    return a == b


def test_every_bundled_experiment_loads_as_written_and_round_trips(tmp_path):
    """Each key of a bundled file is the loaded value, types included; a run folder's config.yaml reloads to it."""
    names = bundled_configs()
    assert len(names) >= 25 and not any(n.startswith("generalist-") for n in names)
    for name in names:
        cfg = load_experiment(name)
        raw = yaml.safe_load((CONFIG_DIR / f"{name}.yaml").read_text())
        raw.pop("extends", None)
        for key, value in raw.items():
            assert _same_typed(getattr(cfg, key), value), (name, key)
        saved = tmp_path / f"{name}.yaml"
        saved.write_text(yaml.safe_dump(asdict(cfg), sort_keys=False))   # as vpdrake.rl.training writes it
        assert _same_typed(asdict(load_experiment(str(saved))), asdict(cfg)), name
        assert not is_generalist(name) and not is_generalist(str(CONFIG_DIR / f"{name}.yaml"))


def test_every_bundled_generalist_config_loads_as_written_and_round_trips(tmp_path):
    names = bundled_generalist_configs()
    assert {"generalist-dagger", "generalist-small", "generalist-peraction"} <= set(names)
    for name in names:
        cfg = load_config(name)
        raw = yaml.safe_load((CONFIG_DIR / f"{name}.yaml").read_text())
        for key, value in raw.items():
            got = getattr(cfg, key)
            assert _same_typed(list(got) if isinstance(got, tuple) else got, value), (name, key)
        saved = tmp_path / f"{name}.yaml"
        saved.write_text(yaml.safe_dump(_plain(asdict(cfg)), sort_keys=False))   # as train_generalist writes it
        assert load_config(str(saved)) == cfg
        assert is_generalist(name) and is_generalist(str(CONFIG_DIR / f"{name}.yaml")) and is_generalist(str(saved))


def test_the_candidates_defaults_are_the_grid_s():
    """_Candidates' defaults are never used (only the keys written are kept), but they say what is: the grid's."""
    from vpdrake.views.candidates import SeedGridParams

    grid = asdict(SeedGridParams())
    c = asdict(_Candidates())
    assert {k: tuple(v) if isinstance(v, list) else v for k, v in c.items() if k in grid} == grid
    assert set(c) - set(grid) == {"set", "n"}


def test_the_schema_s_components_are_the_continuous_env_s():
    from typing import get_args

    from vpdrake.rl.envs.continuous import COMPONENTS
    from vpdrake.rl.experiments import Component, _Fixed

    assert get_args(Component) == COMPONENTS == tuple(f.name for f in fields(_Fixed))


def _sb3_like_zip(path: Path, policy_kwargs: dict) -> Path:
    """A zip with an SB3 `data` entry (JSON) of these policy_kwargs, as SB3 writes a non-JSON dict."""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps({"policy_kwargs": {":type:": "<class 'dict'>", ":serialized:": "", **policy_kwargs}}))
    return path


def test_is_generalist_decides_by_content(tmp_path):
    assert is_generalist(SHIPPED_NAME) and is_generalist(SHIPPED_MODEL)   # by its metadata: no config.yaml beside it
    for word in ("greedy", "ilp", "seed-run01", "generalist-nope", str(tmp_path / "missing.zip")):
        assert not is_generalist(word), word
    # A run folder: its config.yaml decides, whatever the zip holds.
    gen, exp = tmp_path / "gen", tmp_path / "exp"
    for folder, doc in ((gen, GENERALIST), (exp, EXPERIMENT)):
        folder.mkdir()
        (folder / "config.yaml").write_text(yaml.safe_dump(doc))
        (folder / "model.zip").write_bytes(b"not a zip")
    assert is_generalist(gen / "model.zip") and is_generalist(gen / "config.yaml")
    assert not is_generalist(exp / "model.zip") and not is_generalist(exp / "config.yaml")
    # Without a config.yaml beside it (a checkpoint, a copy): the SB3 metadata's feature extractor.
    ckpt = tmp_path / "checkpoints"
    ckpt.mkdir()
    shutil.copy(SHIPPED_MODEL, ckpt / "model_100_steps.zip")
    assert is_generalist(ckpt / "model_100_steps.zip")
    assert not is_generalist(_sb3_like_zip(ckpt / "mlp.zip", {"net_arch": [64, 64]}))
    assert is_generalist(_sb3_like_zip(ckpt / "cnn.zip", {
        "features_extractor_class": "<class 'vpdrake.rl.generalist.features.VoxelCNN'>"}))
    (ckpt / "bad.zip").write_bytes(b"PK not really")
    assert not is_generalist(ckpt / "bad.zip")
    # A YAML file by its planner key; one it cannot read is one line.
    (tmp_path / "dup.yaml").write_text("planner: generalist\nplanner: generalist\n")
    with pytest.raises(VpdrakeError, match="appears twice"):
        is_generalist(tmp_path / "dup.yaml")


def test_is_generalist_on_a_real_sb3_model_of_another_policy(tmp_path):
    """A real SB3 zip (PPO's MLP on CartPole, untrained) is not the generalist; no config.yaml beside it."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    PPO("MlpPolicy", "CartPole-v1", n_steps=8, batch_size=8, policy_kwargs={"net_arch": [8]}, device="cpu").save(
        tmp_path / "cartpole.zip")
    assert not is_generalist(tmp_path / "cartpole.zip")


def test_is_generalist_loads_neither_torch_sb3_nor_drake():
    code = ("import json, sys\nfrom vpdrake.rl.generalist.kind import is_generalist\n"
            f"ok = [is_generalist('generalist'), is_generalist({str(SHIPPED_MODEL)!r}), is_generalist('seed-run01')]\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'stable_baselines3', 'sb3_contrib', "
            "'pydrake'))\nprint(json.dumps([ok, bad]))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == [[True, True, False], []]


def test_the_docs_name_every_key():
    from vpdrake.rl.experiments import _Fixed

    rl = (REPO / "docs" / "rl.md").read_text().split("## Config files: every key checked", 1)[1].split("\n## ", 1)[0]
    gen = (REPO / "docs" / "generalist.md").read_text().split("## The training config's keys", 1)[1].split("\n## ", 1)[0]
    for f in fields(ExperimentConfig):
        assert f"`{f.name}`" in rl, f.name
    for f in (*fields(_Candidates), *fields(_Fixed)):
        assert f"`{f.name}`" in rl, f.name
    for f in fields(GeneralistConfig):
        assert f"`{f.name}`" in gen, f.name
