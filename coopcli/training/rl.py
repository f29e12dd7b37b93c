"""PPO pre-training and GAIL fine-tuning of MLP_acc on `MultiAgentEnv` (stable-baselines3, torch).

Imported only by `coop train acc --method ppo|gail` (the optional `[rl]` extra); nothing else on
the import path of other commands pulls in torch or SB3.

* SB3 sees the E x N agents of the environment as one VecEnv of E*N single-agent envs
  (`AgentVecEnv`): obs = the 9 MLP_acc features normalized with fixed mean/std (those of the
  label acceleration samples, or of the init model), action = acceleration [m/s^2] in
  Box(-b_max, a_max).
* Policy: `net_arch=dict(pi=[16, 16], vf=[64, 64])`, tanh: the mean action is the paper's
  2 x 16 tanh MLP and exports to the MLP_acc file format (`export_policy`) with the
  normalization as in_mean/in_std and out_scale 1. `--init` loads an MLP_acc file into it.
* GAIL (`GailPPO`): a discriminator D (2 x 32 tanh) on (normalized features, a / a_max) pairs,
  trained after every rollout with BCE on the label acceleration samples (expert, label 1) vs
  the rollout's pairs (label 0); the rollout's rewards get `gail_weight * -log(1 - D)`
  (= softplus(logit), clipped at 10) added to the environment's reward (kept so that the
  fine-tuned policy still pays for collisions), then returns and advantages are recomputed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from coopcli.models.mlp import MLP, MLPAcc
from coopcli.training.env import N_FEATURES, MultiAgentEnv


@dataclass(frozen=True)
class PPOConfig:
    total_steps: int = 200_000  # agent steps (vehicle-steps of 0.2 s)
    n_steps: int = 64  # per agent and rollout
    batch_size: int = 1024
    n_epochs: int = 5
    lr: float = 1e-4  # SB3's 3e-4 let the policy drift away from its bc init within a few updates
    clip_range: float = 0.1  # SB3: 0.2; small steps away from the init policy
    target_kl: float | None = 0.03  # stop an update's epochs early past this KL
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.0
    log_std_init: float = -1.0  # initial action std exp(-1) = 0.37 m/s^2 (about bc's own error)
    seed: int = 0
    checkpoint_every: int = 0  # rollouts between checkpoints (0: none)
    # GAIL
    gail_weight: float = 0.3  # GAIL reward -log(1 - D) is ~0.4 per step: at 1.0 it outweighed the speed term
    disc_epochs: int = 2
    disc_lr: float = 1e-3
    disc_batch: int = 512

    def __post_init__(self) -> None:
        if min(self.total_steps, self.n_steps, self.batch_size, self.n_epochs) < 1 or not self.lr > 0:
            raise ValueError("total_steps, n_steps, batch_size, n_epochs >= 1 and lr > 0")
        if not (0 < self.clip_range and 0 < self.gamma <= 1 and (self.target_kl is None or self.target_kl > 0)):
            raise ValueError("clip_range > 0, 0 < gamma <= 1, target_kl > 0 or None")


class AgentVecEnv(VecEnv):
    """The MultiAgentEnv's agents as a flat SB3 VecEnv, observations normalized."""

    def __init__(self, env: MultiAgentEnv, mean: np.ndarray, std: np.ndarray) -> None:
        self.env = env
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)
        obs_space = gym.spaces.Box(-np.inf, np.inf, (N_FEATURES,), dtype=np.float32)
        act_space = gym.spaces.Box(-env.cfg.b_max, env.cfg.a_max, (1,), dtype=np.float32)
        super().__init__(env.n_agents, obs_space, act_space)
        self._actions = np.zeros(env.n_agents)
        self.stats = {"steps": 0, "at_fault": 0, "violations": 0, "speed_term": 0.0}

    def norm(self, x: np.ndarray) -> np.ndarray:
        return ((x - self.mean) / self.std).astype(np.float32)

    def reset(self):
        return self.norm(self.env.reset())

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(-1)

    def step_wait(self):
        r = self.env.step(self._actions)
        done = r.terminated | r.truncated
        term_obs = self.norm(r.terminal_obs)
        infos = [{} for _ in range(self.num_envs)]
        for k in np.nonzero(done)[0]:
            infos[k] = {"terminal_observation": term_obs[k], "TimeLimit.truncated": bool(r.truncated[k])}
        self.stats["steps"] += self.num_envs
        rp = self.env.cfg.reward
        self.stats["at_fault"] += int(r.at_fault.sum())
        self.stats["violations"] += int(r.violation.sum())
        self.stats["speed_term"] += float(r.reward.sum() + rp.collision_penalty * r.at_fault.sum()
                                          + rp.violation_penalty * r.violation.sum())
        return self.norm(r.obs), r.reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name, None)] * len(self._idx(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * len(self._idx(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._idx(indices))

    def _idx(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)


class Discriminator(th.nn.Module):
    def __init__(self, n_in: int = N_FEATURES + 1, hidden: int = 32) -> None:
        super().__init__()
        self.net = th.nn.Sequential(th.nn.Linear(n_in, hidden), th.nn.Tanh(), th.nn.Linear(hidden, hidden), th.nn.Tanh(),
                                    th.nn.Linear(hidden, 1))

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)[..., 0]


class GailPPO(PPO):
    """PPO whose rollout rewards get the GAIL term added before advantages are computed."""

    def setup_gail(self, expert: np.ndarray, cfg: PPOConfig, a_max: float) -> None:
        """expert (M, 10): normalized features and a / a_max of the label samples."""
        self.gail_cfg = cfg
        self.a_max_gail = a_max
        self.expert = th.tensor(expert, dtype=th.float32)
        self.disc = Discriminator()
        self.disc_opt = th.optim.Adam(self.disc.parameters(), lr=cfg.disc_lr)
        self.disc_gen = th.Generator().manual_seed(cfg.seed)
        self.disc_log = {"disc_loss": float("nan"), "d_expert": float("nan"), "d_policy": float("nan"), "r_gail": float("nan")}

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        ok = super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        if not ok or not hasattr(self, "disc"):
            return ok
        obs = th.tensor(rollout_buffer.observations.reshape(-1, N_FEATURES), dtype=th.float32)
        act = np.clip(rollout_buffer.actions.reshape(-1, 1), self.action_space.low[0], self.action_space.high[0])
        pol = th.cat([obs, th.tensor(act / self.a_max_gail, dtype=th.float32)], dim=1)
        self._train_disc(pol)
        with th.no_grad():
            r = th.nn.functional.softplus(self.disc(pol)).clamp(max=10.0).numpy()
        rollout_buffer.rewards += self.gail_cfg.gail_weight * r.reshape(rollout_buffer.rewards.shape)
        self.disc_log["r_gail"] = float(r.mean())
        with th.no_grad():
            last_values = self.policy.predict_values(obs_as_tensor(self._last_obs, self.device))
        rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=self._last_episode_starts)
        return ok

    def _train_disc(self, pol: th.Tensor) -> None:
        cfg = self.gail_cfg
        bce = th.nn.BCEWithLogitsLoss()
        n = len(pol)
        for _ in range(cfg.disc_epochs):
            perm = th.randperm(n, generator=self.disc_gen)
            for i in range(0, n, cfg.disc_batch):
                pb = pol[perm[i:i + cfg.disc_batch]]
                eb = self.expert[th.randint(len(self.expert), (len(pb),), generator=self.disc_gen)]
                lp, le = self.disc(pb), self.disc(eb)
                loss = bce(le, th.ones_like(le)) + bce(lp, th.zeros_like(lp))
                self.disc_opt.zero_grad()
                loss.backward()
                self.disc_opt.step()
        with th.no_grad():
            self.disc_log.update(disc_loss=float(loss), d_expert=float(th.sigmoid(le).mean()),
                                 d_policy=float(th.sigmoid(lp).mean()))


def make_model(venv: AgentVecEnv, cfg: PPOConfig, gail: bool, init: MLPAcc | None, device: str = "cpu") -> PPO:
    th.set_num_threads(1)
    cls = GailPPO if gail else PPO
    n_envs = venv.num_envs
    model = cls("MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=min(cfg.batch_size, cfg.n_steps * n_envs),
                n_epochs=cfg.n_epochs, learning_rate=cfg.lr, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
                clip_range=cfg.clip_range, target_kl=cfg.target_kl,
                ent_coef=cfg.ent_coef, seed=cfg.seed, device=device, verbose=0,
                policy_kwargs=dict(net_arch=dict(pi=[16, 16], vf=[64, 64]), activation_fn=th.nn.Tanh,
                                   log_std_init=cfg.log_std_init))
    # SB3's default logger makes a /tmp/SB3-<date> folder per model; progress goes through our callback
    model.set_logger(Logger(folder=None, output_formats=[]))
    if init is not None:
        load_policy(model, init, venv.mean, venv.std)
    return model


def _pi_layers(model: PPO) -> list[th.nn.Linear]:
    lin = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, th.nn.Linear)]
    return [*lin, model.policy.action_net]


def load_policy(model: PPO, acc: MLPAcc, mean: np.ndarray, std: np.ndarray) -> None:
    """Set the policy's mean network to MLP_acc `acc`, re-expressed for inputs normalized with
    (mean, std) and output in m/s^2 (out_scale folded into the last layer)."""
    net = acc.net
    if len(net.weights) != 3 or net.weights[0].shape[1] != 16 or net.weights[1].shape[1] != 16:
        raise ValueError("--init needs a 2 x 16 MLP_acc")
    # first layer: x_n' = (x - mean)/std is the env's input, the file's net wants (x - m0)/s0
    # (x - m0)/s0 = (x_n' * std + mean - m0) / s0
    w0 = np.asarray(net.weights[0], dtype=float)
    sc = std / net.in_std
    w0n = w0 * sc[:, None]
    b0n = np.asarray(net.biases[0], dtype=float) + ((mean - net.in_mean) / net.in_std) @ w0
    ws = [w0n, np.asarray(net.weights[1], float), np.asarray(net.weights[2], float) * acc.out_scale]
    bs = [b0n, np.asarray(net.biases[1], float), np.asarray(net.biases[2], float) * acc.out_scale]
    with th.no_grad():
        for lin, w, b in zip(_pi_layers(model), ws, bs):
            lin.weight.copy_(th.tensor(w.T, dtype=th.float32))
            lin.bias.copy_(th.tensor(b, dtype=th.float32))


def export_policy(model: PPO, mean: np.ndarray, std: np.ndarray) -> MLP:
    """The policy's mean network as a numpy MLP over raw features (MLPAcc with out_scale 1)."""
    layers = _pi_layers(model)
    ws = tuple(m.weight.detach().double().numpy().T.copy() for m in layers)
    bs = tuple(m.bias.detach().double().numpy().copy() for m in layers)
    return MLP(ws, bs, np.asarray(mean, dtype=float), np.asarray(std, dtype=float))


class ProgressCallback(BaseCallback):
    """Calls on_rollout(done_steps, total_steps, info) after every rollout; writes checkpoints
    (our model format + the SB3 zip) every cfg.checkpoint_every rollouts into ckpt_dir."""

    def __init__(self, total: int, on_rollout: Callable[[int, int, dict], None] | None,
                 save: Callable[[Path], None] | None, ckpt_dir: Path | None, every: int) -> None:
        super().__init__()
        self.total, self.on_rollout, self.save, self.ckpt_dir, self.every = total, on_rollout, save, ckpt_dir, every
        self.rollouts = 0
        self._last = {"steps": 0, "at_fault": 0, "violations": 0, "speed_term": 0.0}
        self.history: list[dict] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts += 1
        st = self.training_env.stats
        d = st["steps"] - self._last["steps"]
        info = {"steps": int(self.num_timesteps), "collisions_per_1k_steps": 1000.0 * (st["at_fault"] - self._last["at_fault"]) / max(d, 1),
                "violations_per_1k_steps": 1000.0 * (st["violations"] - self._last["violations"]) / max(d, 1),
                "mean_speed_reward": (st["speed_term"] - self._last["speed_term"]) / max(d, 1)}
        if hasattr(self.model, "disc_log"):
            info.update(self.model.disc_log)
        self._last = dict(st)
        self.history.append(info)
        if self.on_rollout:
            self.on_rollout(min(self.num_timesteps, self.total), self.total, info)
        if self.save and self.ckpt_dir and self.every and self.rollouts % self.every == 0:
            out = self.ckpt_dir / f"step_{self.num_timesteps:09d}"
            self.save(out)
            self.model.save(str(out / "sb3_ppo.zip"))


def train(env: MultiAgentEnv, mean: np.ndarray, std: np.ndarray, cfg: PPOConfig, *, init: MLPAcc | None = None,
          expert: np.ndarray | None = None, on_rollout: Callable[[int, int, dict], None] | None = None,
          ckpt_dir: Path | None = None, save_ckpt: Callable[[Path, MLP], None] | None = None):
    """Train (PPO; GAIL when `expert` (M, 10) is given) and return (model, exported MLP, history)."""
    venv = AgentVecEnv(env, mean, std)
    model = make_model(venv, cfg, expert is not None, init)
    if expert is not None:
        model.setup_gail(expert, cfg, env.cfg.a_max)
    save = (lambda out: save_ckpt(out, export_policy(model, mean, std))) if save_ckpt else None
    cb = ProgressCallback(cfg.total_steps, on_rollout, save, ckpt_dir, cfg.checkpoint_every)
    model.learn(total_timesteps=cfg.total_steps, callback=cb)
    return model, export_policy(model, mean, std), cb.history


def policy_mean(model: PPO, obs_norm: np.ndarray) -> np.ndarray:
    """The deterministic action (E*N,) of the SB3 policy on normalized obs, clipped to the space."""
    act, _ = model.predict(obs_norm, deterministic=True)
    return np.asarray(act).reshape(-1)


def run_training(label_dirs: list[Path], maps: list, gap, output: Path, *, gail: bool, init: MLPAcc | None,
                 cfg: PPOConfig, scenes_per_map: int = 2, env_cfg=None,
                 on_rollout: Callable[[int, int, dict], None] | None = None) -> dict:
    """`coop train acc --method ppo|gail`: environment over `maps`, normalization (and GAIL's
    expert pairs) from the label acceleration samples, training, export to `output` (MLP_acc file
    format), checkpoints in output/checkpoints, history.json. Returns the model.json metadata."""
    import json

    import torch

    from coopcli.models.model_files import save_model
    from coopcli.models.protocol import ACC_FEATURE_NAMES
    from coopcli.training.train_mlp import load_tables
    from coopcli.training.env import EnvConfig, scenes_from_maps

    env_cfg = env_cfg or EnvConfig()
    df, fp = load_tables(label_dirs, "acc")
    df = df[np.isfinite(df["a"].to_numpy(float))]
    x = df[list(ACC_FEATURE_NAMES)].to_numpy(float)
    mean = x.mean(axis=0)
    std = np.where(x.std(axis=0) > 1e-6, x.std(axis=0), 1.0)
    expert = None
    if gail:
        a = np.clip(df["a"].to_numpy(float), -env_cfg.b_max, env_cfg.a_max) / env_cfg.a_max
        expert = np.c_[(x - mean) / std, a].astype(np.float32)
    env = MultiAgentEnv(scenes_from_maps(maps, scenes_per_map), gap, env_cfg, seed=cfg.seed)
    method = "ppo+gail" if gail else "ppo"
    meta = {"method": method, "hidden": [16, 16], "training_data": fp, "seed": cfg.seed, "torch_version": torch.__version__,
            "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
            "env": {"maps": [m.name for m in maps], "scenes_per_map": scenes_per_map, "n_vehicles": env_cfg.n_vehicles,
                    "dt": env_cfg.dt, "episode_s": env_cfg.episode_s,
                    "speed_weight": env_cfg.reward.speed_weight, "collision_penalty": env_cfg.reward.collision_penalty,
                    "violation_penalty": env_cfg.reward.violation_penalty},
            "init": None if init is None else "given"}
    output = Path(output)

    def save_ckpt(out: Path, net: MLP) -> None:
        save_model(out, "acc", net, meta, 1.0)

    model, net, hist = train(env, mean, std, cfg, init=init, expert=expert, on_rollout=on_rollout,
                             ckpt_dir=output / "checkpoints", save_ckpt=save_ckpt)
    meta["training"] = hist[-1] if hist else {}
    save_model(output, "acc", net, meta, 1.0)
    model.save(str(output / "sb3_ppo.zip"))
    (output / "history.json").write_text(json.dumps(hist, indent=1) + "\n", encoding="utf-8")
    return meta
