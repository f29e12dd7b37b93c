"""PPO / GAIL on the multi-agent env (needs the [rl] extra: stable-baselines3 + torch)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (optional [rl] extra)")

from coopcli.map.scenario_io import load_scenario  # noqa: E402
from coopcli.models.gap_acceptance import RuleGapAcceptance  # noqa: E402
from coopcli.models.mlp import MLP, MLPAcc  # noqa: E402
from coopcli.models.model_files import load_model, reference_forward  # noqa: E402
from coopcli.models.protocol import ACC_FEATURE_NAMES, GAP_FEATURE_NAMES  # noqa: E402
from coopcli.training import rl  # noqa: E402
from coopcli.training.env import EnvConfig, MultiAgentEnv, scenes_from_maps  # noqa: E402

MAPS = Path(__file__).resolve().parents[2] / "maps"


def _env(n=4, seed=0):
    scenes = scenes_from_maps([load_scenario(MAPS / "t-junction.json")])
    return MultiAgentEnv(scenes, RuleGapAcceptance(), EnvConfig(n_vehicles=n), seed=seed)


def _norm():
    return np.array([30, 5, 13, 0.5, 50, 6, 0.2, 3, 60.0]), np.array([25, 4, 1, 0.5, 35, 5, 0.4, 4, 35.0])


def test_exported_policy_reproduces_the_network():
    mean, std = _norm()
    env = _env()
    model, net, hist = rl.train(env, mean, std, rl.PPOConfig(total_steps=256, n_steps=32, batch_size=64, n_epochs=1))
    assert hist and "collisions_per_1k_steps" in hist[0]
    obs = env.reset()
    want = rl.policy_mean(model, (obs - mean) / std)
    exact = np.clip(reference_forward(net, obs)[:, 0], -9.0, 3.0)
    fast = np.clip(net(obs)[:, 0], -9.0, 3.0)
    np.testing.assert_allclose(exact, want, atol=1e-4)
    np.testing.assert_allclose(fast, want, atol=2e-3)  # Pade tanh


def test_init_from_a_model_file_keeps_its_outputs():
    mean, std = _norm()
    rng = np.random.default_rng(1)
    src = MLP.random(9, 1, rng)
    src = MLP(src.weights, src.biases, mean * 0.9, std * 1.1)
    acc = MLPAcc(src, out_scale=0.7)
    env = _env()
    venv = rl.AgentVecEnv(env, mean, std)
    model = rl.make_model(venv, rl.PPOConfig(n_steps=16, batch_size=32), gail=False, init=acc)
    obs = env.reset()
    want = np.clip(reference_forward(src, obs)[:, 0] * 0.7, -9.0, 3.0)
    np.testing.assert_allclose(rl.policy_mean(model, (obs - mean) / std), want, atol=1e-4)
    np.testing.assert_allclose(reference_forward(rl.export_policy(model, mean, std), obs)[:, 0],
                               reference_forward(src, obs)[:, 0] * 0.7, atol=1e-4)


def test_gail_adds_the_discriminator_reward():
    mean, std = _norm()
    env = _env()
    rng = np.random.default_rng(0)
    expert = np.c_[rng.normal(size=(500, 9)), rng.uniform(-1, 1, 500)].astype(np.float32)
    model, net, hist = rl.train(env, mean, std, rl.PPOConfig(total_steps=256, n_steps=32, batch_size=64, n_epochs=1),
                                expert=expert)
    assert np.isfinite(hist[-1]["disc_loss"]) and hist[-1]["r_gail"] > 0


def test_cli_train_ppo_then_gail_writes_the_model_format(tmp_path):
    from typer.testing import CliRunner

    from coopcli.cli.main import app

    rng = np.random.default_rng(0)
    lab = tmp_path / "labels"
    lab.mkdir()
    n = 400
    acc = pd.DataFrame(rng.uniform(0, 20, (n, 9)), columns=list(ACC_FEATURE_NAMES))
    acc["a"] = rng.normal(0, 1, n)
    acc["recording_id"] = np.repeat(["r0", "r1"], n // 2)
    acc["scene_kind"] = "intersection"
    acc.to_parquet(lab / "acc.parquet")
    gap = pd.DataFrame(rng.uniform(0, 20, (4, 4)), columns=list(GAP_FEATURE_NAMES))
    gap.assign(i_first=True, recording_id="r0", scene_kind="intersection").to_parquet(lab / "gap.parquet")
    runner = CliRunner()
    common = ["--steps", "200", "--map", str(MAPS / "t-junction.json"), "--scenes-per-map", "1", "--checkpoint-every", "1"]
    r = runner.invoke(app, ["train", "acc", str(lab), "-o", str(tmp_path / "ppo"), "--method", "ppo", *common])
    assert r.exit_code == 0, r.output
    assert load_model(tmp_path / "ppo").meta["method"] == "ppo"
    assert any((tmp_path / "ppo" / "checkpoints").iterdir())
    r = runner.invoke(app, ["train", "acc", str(lab), "-o", str(tmp_path / "gail"), "--method", "gail",
                            "--init", str(tmp_path / "ppo"), *common])
    assert r.exit_code == 0, r.output
    m = load_model(tmp_path / "gail")
    assert m.kind == "acc" and m.meta["method"] == "ppo+gail" and m.net.weights[0].shape == (9, 16)


def test_training_writes_no_sb3_log_folder(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3's default logger would write
    mean, std = _norm()
    rl.train(_env(n=2), mean, std, rl.PPOConfig(total_steps=64, n_steps=16, batch_size=32, n_epochs=1))
    assert not list(tmp_path.glob("SB3-*"))
