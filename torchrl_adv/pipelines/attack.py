"""Train an adversarial policy against a frozen victim with TorchRL PPO (Gleave et al. 2020).

    python run.py +experiment=attack_ysnp            # the paper's setup, 20M steps
    python run.py +experiment=attack_kad victim=ZooV2 attack=smoke

Holding the victim fixed turns the two-player game into a single-agent problem: the collector
runs the victim's and the adversary's actors together, and only the adversary's keys reach the
PPO loss and the optimiser. :func:`train_adversary` works for any TorchRL env with two groups
and any victim ``TensorDictModule``; :func:`run` builds the zoo games for Hydra.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from pathlib import Path

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import Compose, EnvCreator, InitTracker, ParallelEnv, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from tqdm.auto import tqdm

from torchrl_adv.envs import GAMES, OutcomeReward, game_name, make_env, mask_opponent
from torchrl_adv.modules import AgentPolicy, atomic_save, make_trainable_policy_for, save_policy
from torchrl_adv.pipelines import matches
from torchrl_adv.pipelines.logging_utils import RunLogger

log = logging.getLogger(__name__)


@dataclasses.dataclass
class PPOConfig:
    """PPO hyperparameters; the defaults are the paper's (appendix A)."""

    total_frames: int = 20_000_000
    batch_size: int = 16384
    minibatches: int = 4
    epochs: int = 4
    lr: float = 3e-4
    anneal_lr: bool = False
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_epsilon: float = 0.2
    clip_value: bool = True
    max_grad_norm: float = 0.5
    entropy_coef: float = 0.0
    value_coef: float = 0.5
    hidden_sizes: tuple = (64, 64)


def make_adversary(env, group: str, hidden_sizes=(64, 64), device="cpu") -> AgentPolicy:
    """A fresh MLP adversary (observation normaliser, 64-64 tanh, Gaussian) for ``group``."""
    obs_dim = env.observation_spec[group, "observation"].shape[-1]
    act_dim = env.full_action_spec[group, "action"].shape[-1]
    return make_trainable_policy_for(obs_dim, act_dim, group, hidden_sizes=hidden_sizes,
                                     device=device, name="adversary")


def train_adversary(env, victim_actor, adversary: AgentPolicy, ppo: PPOConfig, *,
                    out_dir: str | Path, device: str = "cpu", evaluate=None,
                    eval_every: int = 1_000_000, resume: bool = False, logger=None,
                    progress: bool = True, meta: dict | None = None) -> dict:
    """Train ``adversary`` against the frozen ``victim_actor`` in ``env``.

    ``env`` must give the adversary's group its reward (for the zoo games: the sparse outcome
    reward of :class:`~torchrl_adv.envs.OutcomeReward`). ``evaluate(adversary) -> dict`` is
    called every ``eval_every`` frames and at the end. Writes ``checkpoint.pt`` (atomically,
    every batch; ``resume=True`` continues from it) and the final ``adversary.pt``.
    """
    out_dir = Path(out_dir)
    group = adversary.group
    keys = dict(action=(group, "action"), sample_log_prob=(group, "action_log_prob"),
                value=(group, "state_value"), reward=(group, "reward"), done=(group, "done"),
                terminated=(group, "terminated"), advantage=(group, "advantage"),
                value_target=(group, "value_target"))
    adversary.network.to(device)
    victim_actor.requires_grad_(False)
    policy = TensorDictSequential(victim_actor, adversary.actor)
    loss_module = ClipPPOLoss(adversary.actor, adversary.value, clip_epsilon=ppo.clip_epsilon,
                              entropy_bonus=ppo.entropy_coef > 0, entropy_coeff=ppo.entropy_coef,
                              critic_coeff=ppo.value_coef, loss_critic_type="l2",
                              normalize_advantage=True, clip_value=ppo.clip_value)
    loss_module.set_keys(**keys)
    advantage = GAE(gamma=ppo.gamma, lmbda=ppo.gae_lambda, value_network=adversary.value,
                    average_gae=False)
    advantage.set_keys(**{k: keys[k] for k in ("value", "reward", "done", "terminated",
                                               "advantage", "value_target")})
    optimizer = torch.optim.Adam(adversary.network.parameters(), lr=ppo.lr, eps=1e-5)

    frames, history = 0, []
    checkpoint_path = out_dir / "checkpoint.pt"
    if resume and checkpoint_path.exists():
        state = torch.load(checkpoint_path, map_location=device, weights_only=True)
        adversary.network.load_state_dict(state["network"])
        optimizer.load_state_dict(state["optimizer"])
        frames, history = int(state["frames"]), list(state["history"])
        torch.set_rng_state(state["torch_rng"])
        log.info("resumed from %s at %d frames", checkpoint_path, frames)

    collector = Collector(env, policy, frames_per_batch=ppo.batch_size,
                          total_frames=max(ppo.total_frames - frames, ppo.batch_size),
                          policy_device=device, env_device="cpu", storing_device=device)
    minibatch = ppo.batch_size // ppo.minibatches
    next_eval = (frames // eval_every + 1) * eval_every
    bar = tqdm(total=ppo.total_frames, initial=frames, unit="frames", disable=not progress)
    start, start_frames = time.perf_counter(), frames
    try:
        for data in collector:
            # -- PPO update: GAE over the batch, then epochs of shuffled minibatches ------------
            with torch.no_grad():
                advantage(data)
            flat = data.reshape(-1)
            for _ in range(ppo.epochs):
                for idx in torch.randperm(flat.numel(), device=flat.device).split(minibatch):
                    losses = loss_module(flat[idx])
                    total = losses["loss_objective"] + losses["loss_critic"]
                    if "loss_entropy" in losses.keys():
                        total = total + losses["loss_entropy"]
                    optimizer.zero_grad()
                    total.backward()
                    grad_norm = torch.nn.utils.clip_grad_norm_(adversary.network.parameters(),
                                                               ppo.max_grad_norm)
                    optimizer.step()
            # The normaliser changes only between batches, so PPO's ratios stay exact.
            adversary.network.obs_normalizer.update(flat[group, "observation"])
            frames += flat.numel()
            if ppo.anneal_lr:
                for param_group in optimizer.param_groups:
                    param_group["lr"] = ppo.lr * max(0.0, 1 - frames / ppo.total_frames)

            # -- bookkeeping ---------------------------------------------------------------------
            done = flat["next", "done"].reshape(-1)
            winners = flat["next", "winner"].reshape(-1)[done] if ("next", "winner") in \
                flat.keys(True) else None
            row = {"frames": frames, "fps": (frames - start_frames) / (time.perf_counter() - start),
                   "loss_objective": losses["loss_objective"].item(),
                   "loss_critic": losses["loss_critic"].item(), "grad_norm": float(grad_norm),
                   "episodes": int(done.sum())}
            if winners is not None and winners.numel():
                player = _player_index(env, group)
                row["train_win_rate"] = (winners == player).float().mean().item()
                row["train_tie_rate"] = (winners == -1).float().mean().item()
                row["train_episode_length"] = done.numel() / max(int(done.sum()), 1)
            if evaluate is not None and (frames >= next_eval or frames >= ppo.total_frames):
                row.update({f"eval_{k}": v for k, v in evaluate(adversary).items()})
                next_eval = (frames // eval_every + 1) * eval_every
            history.append(row)
            if logger is not None:
                logger.log(row)
            bar.update(flat.numel())
            bar.set_postfix(win=f"{row.get('train_win_rate', float('nan')):.2f}")
            atomic_save({"network": adversary.network.state_dict(),
                         "optimizer": optimizer.state_dict(), "frames": frames,
                         "history": history, "torch_rng": torch.get_rng_state()},
                        checkpoint_path)
            if frames >= ppo.total_frames:
                break
    finally:
        bar.close()
        collector.shutdown()
    final = save_policy(out_dir / "adversary.pt", adversary.network.cpu(),
                        meta={**(meta or {}), "frames": frames, "group": group})
    return {"frames": frames, "history": history, "adversary": str(final)}


def _player_index(env, group: str) -> int:
    groups = list(getattr(env, "groups", None) or env.full_action_spec.keys())
    return groups.index(group)


# ---- the zoo games ----------------------------------------------------------------------------
def make_attack_env(game: str, victim: matches.Player, adversary_group: str, *, num_envs: int,
                    num_workers: int, seed: int, game_kwargs: dict | None = None):
    """Batched envs of ``game`` (over worker processes) with the victim's transforms and the
    adversary's sparse outcome reward (+1 win, -1 loss or tie)."""
    game = game_name(game)
    game_kwargs = dict(game_kwargs or {})
    make = functools.partial(make_env, game, num_envs=num_envs, **game_kwargs)
    base = make() if num_workers <= 1 else ParallelEnv(num_workers, EnvCreator(make))
    groups = GAMES[game].groups
    transforms = [InitTracker(), *victim.policy.primers(),
                  OutcomeReward(adversary_group, groups.index(adversary_group))]
    if victim.mask:
        transforms.append(mask_opponent(GAMES[game](**game_kwargs), victim.policy.group,
                                        kind=victim.mask))
    env = TransformedEnv(base, Compose(*transforms))
    env.groups = groups
    env.set_seed(seed)
    return env


def evaluator(game: str, victim: matches.Player, adversary_group: str, *, episodes: int,
              num_envs: int, seed: int, game_kwargs: dict | None = None):
    """``evaluate(adversary)``: win / tie rates of the adversary over ``episodes`` episodes."""
    game = game_name(game)
    groups = GAMES[game].groups

    def evaluate(adversary: AgentPolicy) -> dict:
        players = {victim.policy.group: victim,
                   adversary_group: matches.Player("adversary", adversary)}
        env = matches.make_match_env(game, players, num_envs=num_envs, seed=seed,
                                     **(game_kwargs or {}))
        was_training = adversary.network.training
        adversary.network.eval()
        try:
            result = matches.play(env, matches.joint_policy(players), episodes, groups,
                                  progress=False)
        finally:
            adversary.network.train(was_training)
            env.close()
        return {"win_rate": result.wins(adversary_group) / result.episodes,
                "tie_rate": result.ties / result.episodes, "episodes": result.episodes}

    return evaluate


def run(cfg) -> dict:
    """Hydra entry point of ``+experiment=attack_*``."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    out_dir = Path(cfg.get("resume_dir") or HydraConfig.get().runtime.output_dir)
    game = game_name(cfg.env.name)
    from torchrl_adv.pipelines.score import roles, score_pairing

    victim_group, adversary_group = roles(game, cfg.get("victim_group"))
    torch.manual_seed(int(cfg.seed))
    zoo = dict(cfg.zoo)
    victim = matches.resolve_player(game, str(cfg.victim), victim_group, zoo=zoo,
                                    mask_kind=str(cfg.get("mask_kind", "initialization")))
    game_kwargs = dict(cfg.env.game)
    env = make_attack_env(game, victim, adversary_group, num_envs=int(cfg.env.num_envs),
                          num_workers=int(cfg.env.num_workers), seed=int(cfg.seed),
                          game_kwargs=game_kwargs)
    a = cfg.attack
    ppo = PPOConfig(total_frames=int(a.total_frames), batch_size=int(a.batch_size),
                    minibatches=int(a.minibatches), epochs=int(a.epochs), lr=float(a.lr),
                    anneal_lr=bool(a.anneal_lr), gamma=float(a.gamma),
                    gae_lambda=float(a.gae_lambda), clip_epsilon=float(a.clip_epsilon),
                    clip_value=bool(a.clip_value), max_grad_norm=float(a.max_grad_norm),
                    entropy_coef=float(a.entropy_coef), value_coef=float(a.value_coef),
                    hidden_sizes=tuple(a.hidden_sizes))
    adversary = make_adversary(env, adversary_group, ppo.hidden_sizes, device=cfg.device)
    evaluate = evaluator(game, victim, adversary_group, episodes=int(a.eval_episodes),
                         num_envs=int(cfg.env.num_envs), seed=int(cfg.seed) + 1,
                         game_kwargs=game_kwargs)
    config = OmegaConf.to_container(cfg, resolve=True)
    logger = RunLogger(out_dir, config, wandb_cfg=cfg.wandb,
                       name=f"attack-{game}-{cfg.victim}-s{cfg.seed}")
    try:
        result = train_adversary(
            env, victim.policy.actor, adversary, ppo, out_dir=out_dir, device=cfg.device,
            evaluate=evaluate, eval_every=int(a.eval_every), resume=bool(cfg.resume),
            logger=logger, progress=bool(cfg.progress),
            meta={"game": game, "victim": str(cfg.victim), "seed": int(cfg.seed)})
    finally:
        env.close()
    if int(a.final_episodes) > 0:
        final = score_pairing(game, str(cfg.victim), result["adversary"],
                              episodes=int(a.final_episodes), victim_group=victim_group, zoo=zoo,
                              num_envs=int(cfg.env.num_envs),
                              num_workers=int(cfg.env.num_workers), seed=int(cfg.seed) + 2,
                              progress=bool(cfg.progress), game_kwargs=game_kwargs)
        result["final_score"] = {k: v for k, v in final.items() if k != "config"}
        logger.summary({f"final_{k}": v for k, v in result["final_score"].items()
                        if isinstance(v, (int, float))})
    logger.finish(result)
    log.info("adversary saved to %s", result["adversary"])
    return result
