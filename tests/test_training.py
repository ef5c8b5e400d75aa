"""`vpdrake train` / `vpdrake evaluate` on a small config: models save, reload to the same numbers, bad files fail."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml

from vpdrake.rl.experiments import bundled_configs, load_experiment


def vpdrake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *args], capture_output=True, text=True,
                          timeout=600)


def evaluated(model, json_out, episodes: int) -> dict:
    """`vpdrake evaluate MODEL --episodes N --json OUT`, checked to succeed; the JSON it wrote."""
    r = vpdrake("evaluate", str(model), "--episodes", str(episodes), "--json", str(json_out))
    assert r.returncode == 0, r.stderr
    return json.loads(json_out.read_text())


def _config(tmp_path, algorithm: str, hp: dict, budget: int = 3, name: str = "small"):
    doc = {"name": name, "algorithm": algorithm, "workpiece": "flange", "budget": budget, "episodes": 60,
           "candidates": {"set": "seed-square", "step_x": 0.15, "step_y": 0.15, "z_offsets": [0.42],
                          "yaws_deg": [45.0, 225.0]},
           "hyperparameters": hp}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_bundled_seed_configs_load():
    names = bundled_configs()
    for run in ("01", "03", "04", "05", "06", "10", "11", "12", "14", "15", "16", "17", "18"):
        assert f"seed-run{run}" in names
        cfg = load_experiment(f"seed-run{run}")
        assert cfg.seed_result["final_mean_coverage"] > 0 and cfg.reward == "total_area"


@pytest.mark.parametrize("algorithm, hp, steps", [("qlearning", {"epsilon_decay": 0.98}, "180"),
                                                  ("dqn", {"learning_rate": 0.001, "net_arch": [32, 32]}, "300")])
def test_train_evaluate_reload(tmp_path, algorithm, hp, steps):
    cfg = _config(tmp_path, algorithm, hp, name=f"small-{algorithm}")
    out = tmp_path / "run"
    r = vpdrake("train", str(cfg), "--steps", steps, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "model.zip").is_file() and (out / "config.yaml").is_file()
    results = [evaluated(out / "model.zip", tmp_path / f"eval{k}.json", 3) for k in range(2)]
    assert results[0]["coverage"] == results[1]["coverage"]
    c = results[0]["coverage"]["inspectable"]
    assert 0 < c["mean"] <= c["max"] <= 1
    assert results[0]["greedy_same_budget"]["inspectable"] > 0
    assert len(results[0]["best_rollout"]) == 3 and len(set(results[0]["best_rollout"])) == 3


def test_bad_and_mismatched_models_give_one_line(tmp_path):
    cfg = _config(tmp_path, "qlearning", {}, name="small-q")
    out = tmp_path / "run"
    assert vpdrake("train", str(cfg), "--steps", "30", "--out", str(out)).returncode == 0
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.yaml").write_text((out / "config.yaml").read_text())
    (bad / "model.zip").write_bytes(b"not a zip at all")
    r = vpdrake("evaluate", str(bad / "model.zip"))
    assert r.returncode == 2 and "not a zip" in r.stderr and "Traceback" not in r.stderr
    # The same model against a config with another action set: it says what it expects.
    other = yaml.safe_load((out / "config.yaml").read_text())
    other["candidates"]["yaws_deg"] = [45.0]
    (out / "config.yaml").write_text(yaml.safe_dump(other))
    r = vpdrake("evaluate", str(out / "model.zip"))
    assert r.returncode == 2 and "actions" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("algorithm, hp", [
    ("ppo", {"n_steps": 32, "batch_size": 16, "net_arch": [32, 32]}),
    ("sac", {"learning_starts": 16, "batch_size": 16, "ent_coef": "auto_0.01", "net_arch": [32, 32]})])
def test_the_continuous_environment_trains_and_reloads(tmp_path, algorithm, hp):
    doc = {"name": f"small-{algorithm}", "algorithm": algorithm, "env": "continuous", "workpiece": "flange",
           "budget": 3, "episodes": 20, "candidates": {}, "hyperparameters": hp}
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump(doc))
    out = tmp_path / "run"
    r = vpdrake("train", str(cfg), "--steps", "64", "--checkpoint-every", "32", "--out", str(out))
    assert r.returncode == 0, r.stderr
    results = [evaluated(out / "model.zip", tmp_path / f"e{k}.json", 2) for k in range(2)]
    res = results[0]
    assert res["coverage"] == results[1]["coverage"] and res["best_rollout"] == results[1]["best_rollout"]
    # best_model.zip is the checkpoint scoring most, and evaluates to its recorded score.
    best = json.loads((out / "train.json").read_text())["best_checkpoint"]
    assert best["coverage"] == max(best["checkpoints"].values()) and (out / "best_model.zip").is_file()
    assert set(best["checkpoints"]) == {"32", "64"}
    again = evaluated(out / "best_model.zip", tmp_path / "best.json", 1)
    assert again["coverage"]["inspectable"]["mean"] == pytest.approx(best["coverage"], abs=1e-12)
    c = res["coverage"]
    assert 0 < c["inspectable"]["mean"] <= 1 and c["total_area"]["mean"] < c["inspectable"]["mean"]
    assert res["greedy_same_budget"]["inspectable"] > 0
    assert len(res["best_rollout"]) == 3 and all(len(a) == 2 for a in res["best_rollout"])


def test_a_resumed_qlearning_run_equals_the_uninterrupted_one(tmp_path):
    """Checkpoints hold the table, exploration rate and random state: 30 + 30 steps == 60 steps exactly."""
    import numpy as np

    cfg = _config(tmp_path, "qlearning", {"epsilon_decay": 0.95}, name="small-resume")
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert vpdrake("train", str(cfg), "--steps", "60", "--checkpoint-every", "30", "--out", str(whole)).returncode == 0
    assert vpdrake("train", str(cfg), "--steps", "30", "--checkpoint-every", "30", "--out", str(split)).returncode == 0
    first = json.loads((split / "train.json").read_text())["seconds"]
    r = vpdrake("train", str(cfg), "--steps", "60", "--checkpoint-every", "30", "--out", str(split), "--resume")
    assert r.returncode == 0, r.stderr
    info = json.loads((split / "train.json").read_text())
    # The resumed part's time, and the earlier part's beside it (the whole run's train time is their sum).
    assert info["resumed_from"] == 30 and info["earlier_seconds"] == first > 0
    a, b = np.load(whole / "model.zip"), np.load(split / "model.zip")
    assert np.abs(a["q"]).sum() > 0 and np.array_equal(a["q"], b["q"])
    assert np.array_equal(a["history"], b["history"]) and len(a["history"]) == 20


def test_a_killed_run_says_how_far_it_got(tmp_path):
    """train.json is written at every checkpoint: a stopped run reports the steps of its last one and its time."""
    from vpdrake.util.errors import VpdrakeError
    from vpdrake.rl.experiments import build_setup
    from vpdrake.rl.training import train

    setup = build_setup(load_experiment(str(_config(tmp_path, "dqn", {"net_arch": [16, 16]}, name="small-kill"))))

    def stop(done: int, total: int) -> None:
        if done >= 150:
            raise KeyboardInterrupt

    with pytest.raises(VpdrakeError, match="checkpoint at 150 of 300 steps"):
        train(setup, tmp_path / "run", steps=300, progress=stop, checkpoint_every=100)
    info = json.loads((tmp_path / "run" / "train.json").read_text())
    assert info["finished"] is False and info["steps_done"] == 150 and info["steps"] == 300 and info["seconds"] > 0


def test_vectorised_dqn_checkpoints_and_resumes(tmp_path):
    """Two subprocess environments; checkpoints every 100 steps; --resume extends the run to more steps."""
    cfg = _config(tmp_path, "dqn", {"learning_rate": 0.001, "net_arch": [16, 16]}, name="small-vec")
    out = tmp_path / "run"
    r = vpdrake("train", str(cfg), "--steps", "200", "--envs", "2", "--checkpoint-every", "100", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "train.json").read_text())["n_envs"] == 2
    assert {p.name for p in (out / "checkpoints").glob("model_*_steps.zip")} == {"model_100_steps.zip",
                                                                                 "model_200_steps.zip"}
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    r = vpdrake("train", str(cfg), "--steps", "300", "--envs", "2", "--checkpoint-every", "100", "--out", str(out),
                "--resume")
    assert r.returncode == 0, r.stderr
    info = json.loads((out / "train.json").read_text())
    assert info["resumed_from"] == 200 and (out / "checkpoints" / "model_300_steps.zip").is_file()
    from stable_baselines3 import DQN

    # Off-policy collection advances in train_freq x n_envs chunks, so the run may end a few steps past 300.
    assert 300 <= DQN.load(out / "model.zip", device="cpu").num_timesteps < 300 + 4 * 2
    # A changed config cannot resume that run.
    doc = yaml.safe_load(cfg.read_text())
    doc["budget"] = 4
    cfg.write_text(yaml.safe_dump(doc))
    r = vpdrake("train", str(cfg), "--steps", "400", "--out", str(out), "--resume")
    assert r.returncode == 2 and "config differs" in r.stderr and "Traceback" not in r.stderr


def test_an_algorithm_for_the_other_action_space_gives_one_line(tmp_path):
    cfg = _config(tmp_path, "sac", {}, name="small-sac-discrete")
    r = vpdrake("train", str(cfg), "--steps", "10", "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "needs env: continuous" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("keys, message", [
    ({"extends": "seed-run14", "regions": 0}, "regions must be a whole number in [1, 100000], got 0"),
    ({"extends": "seed-run14", "reward_growth": -1.5}, "reward_growth must be a number above 0, got -1.5"),
    ({"extends": "seed-run14", "seeable_regions": "yes"}, "seeable_regions must be true or false, got 'yes'"),
    ({"extends": "seed-run16", "regions": 32}, "regions applies to env: continuous only"),
    ({"extends": "seed-run16", "observe_left": True}, "observe_left applies to env: continuous only")])
def test_bad_continuous_keys_give_one_line(tmp_path, keys, message):
    cfg = tmp_path / "keys.yaml"
    cfg.write_text(yaml.safe_dump({"name": "keys", **keys}))
    r = vpdrake("train", str(cfg), "--steps", "10", "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


def test_ours_configs_extend_a_seed_run():
    """`extends:` keeps the seed run's mesh, pose, actions and budget and changes only the agent."""
    for name in bundled_configs():
        cfg = load_experiment(name)
        if not name.startswith("ours-run"):
            continue
        seed = load_experiment("seed-run" + name.split("-")[1][3:])
        assert (cfg.workpiece, cfg.pose_xyzrpy, cfg.candidates, cfg.budget, cfg.env, cfg.free, cfg.fixed) == \
            (seed.workpiece, seed.pose_xyzrpy, seed.candidates, seed.budget, seed.env, seed.free, seed.fixed), name
        assert cfg.seed_result is None


def test_rl_table_rows_respect_the_proven_bound(tmp_path):
    """The README table's command: a row per config; no agent or greedy beats HiGHS's proven upper bound."""
    cfg = _config(tmp_path, "qlearning", {"epsilon_decay": 0.95}, name="small-table")
    j = tmp_path / "rows.json"
    r = subprocess.run([sys.executable, "-m", "vpdrake.bench.rl_table", str(cfg), "--runs", str(tmp_path / "runs"),
                        "--json", str(j)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    (row,) = json.loads(j.read_text())
    assert "| small-table | qlearning |" in r.stdout
    # The config's reward is the inspectable area (the flange rests on the table): compare in that measure.
    assert row["bound_normalisation"] == "inspectable"
    assert 0 < row["agent_inspectable"] <= row["ilp_bound"] + 1e-9
    assert 0 < row["greedy_inspectable"] <= row["ilp_bound"] + 1e-9
    assert row["steps"] == row["seed_steps"] == 60 * 3
    assert 0 < row["sensor_alone_bound"] <= 1


def _continuous_table_row(tmp_path, name: str, *flags: str) -> tuple[str, dict]:
    """`rl_table` on a small continuous PPO config (two views of the flange): its printout and its one row."""
    doc = {"name": name, "algorithm": "ppo", "env": "continuous", "workpiece": "flange", "budget": 2,
           "episodes": 16, "candidates": {}, "hyperparameters": {"n_steps": 16, "batch_size": 16, "net_arch": [16]}}
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(yaml.safe_dump(doc))
    j = tmp_path / "rows.json"
    r = subprocess.run([sys.executable, "-m", "vpdrake.bench.rl_table", str(cfg), *flags, "--runs",
                        str(tmp_path / "runs"), "--json", str(j)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    (row,) = json.loads(j.read_text())
    return r.stdout, row


def test_rl_table_continuous_row(tmp_path):
    """A continuous row: greedy over the reference grid, random views, and the sensor-alone grid figures."""
    stdout, row = _continuous_table_row(tmp_path, "small-c", "--best")
    assert "| small-c | ppo | continuous x-y |" in stdout and "random views" in stdout
    assert row["best_steps"] == 32 and row["greedy_note"] == "16^2 actions"
    assert 0 < row["random"] and 0 < row["greedy"] <= 1
    # Two views of the grid cannot cover more than everything the grid sees; the ILP's bound holds.
    assert 0 < row["sensor_alone_bound"] <= row["sensor_alone_union"] <= 1


def test_rl_table_continuous_row_in_the_seed_setting(tmp_path):
    """--setting seed on a continuous config: the sensor alone at every commanded pose. Greedy then picks
    from the very views the sensor-alone ILP is solved over, so HiGHS's bound caps it and the agent."""
    _, row = _continuous_table_row(tmp_path, "small-cs", "--setting", "seed")
    assert row["config"] == "small-cs-seed-setting" and row["setting"] == "seed"
    assert row["bound_normalisation"] == "inspectable"
    assert 0 < row["greedy_inspectable"] <= row["sensor_alone_bound"] + 1e-9
    assert 0 < row["agent_inspectable"] <= row["sensor_alone_union"] + 1e-9


def test_the_seed_setting_masks_nothing_and_bounds_the_robot_setting(tmp_path):
    """setting: seed puts the sensor alone at every pose (one viewpoint, 256 px): nothing is masked for
    reachability, and sensor_alone_bound is HiGHS's bound on that setting's own matrix."""
    import numpy as np

    from vpdrake.rl.evaluation import sensor_alone_bound
    from vpdrake.planning.selection import plan_views
    from vpdrake.rl.experiments import build_setup

    doc = yaml.safe_load(_config(tmp_path, "qlearning", {}, name="small-seed").read_text())
    robot = build_setup(load_experiment(str(_config(tmp_path, "qlearning", {}, name="small-robot"))))
    path = tmp_path / "seed.yaml"
    path.write_text(yaml.safe_dump({**doc, "setting": "seed"}))
    seed = build_setup(load_experiment(str(path)))
    assert seed.env.reachable.all() and seed.env.action_masks().all()
    assert not robot.env.reachable.all()  # this grid has views the robot cannot take
    s = seed.prepared.engine.samples
    w = s.areas * s.inspectable
    best = plan_views(seed.prepared.pool_matrix, w, k=3, planner="ilp", time_limit=10)
    bound = sensor_alone_bound(seed)
    assert bound["upper_bound"] == pytest.approx(best.bound / w.sum(), rel=1e-6)
    assert np.isclose(seed.prepared.engine.samples.areas.sum(), robot.prepared.engine.samples.areas.sum())
