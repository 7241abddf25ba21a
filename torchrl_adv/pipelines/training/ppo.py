"""PPO for one player against fixed others, with TorchRL's collectors, ``ClipPPOLoss`` and GAE.

:func:`train_ppo` is the whole training loop: the attack trains an adversary against a frozen
victim with it, the defence fine-tunes a victim against fixed opponents. Recurrent learners
(the zoo's LSTM victims) are trained on whole sequences in TorchRL's recurrent mode.
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import EnvBase
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from tqdm.auto import tqdm

from torchrl_adv.modules import AgentPolicy, check_meta, save_policy
from torchrl_adv.pipelines import runs
from torchrl_adv.pipelines.runs.interrupts import start_workers
from torchrl_adv.pipelines.settings import CollectorSettings, PPOConfig
from torchrl_adv.pipelines.training.reward_norm import ReturnStdNormalizer

log = logging.getLogger(__name__)


def minibatch_means(losses: list) -> dict[str, float]:
    """The mean over minibatches of every scalar entry of the loss outputs ``losses``."""
    stacked = torch.stack(losses)
    return {key: stacked.get(key).float().mean().item() for key in stacked.keys()
            if stacked.get(key)[0].numel() == 1}


def collector_devices(env: EnvBase, device) -> dict:
    """The devices of a one-process collector of ``env`` for a learner on ``device``: an env on
    the CPU steps there, the policy and the stored batches on ``device``; an env on a GPU (the
    warp backend there) keeps everything on its device, which must then be ``device``."""
    device = torch.device(device)
    if env.device is None or env.device.type == "cpu":
        return {"env_device": torch.device("cpu"), "policy_device": device,
                "storing_device": device}
    if (env.device.type, env.device.index or 0) != (device.type, device.index or 0):
        raise ValueError(f"the env steps on {env.device} (env.backend=warp) but device={device}: "
                         "the collector keeps the data on the env's device, so the networks "
                         f"go there too: set device={env.device} (or env.warp_device=cpu)")
    return {"env_device": env.device, "policy_device": env.device, "storing_device": env.device}


class RecentRate:
    """Time left from the rate of the last ``window`` batches, the first batch left out once
    there are others (it holds the collector's start: worker processes, imports, warm-up), so
    that the estimate follows the steady rate rather than the start's."""

    def __init__(self, window: int = 10):
        self.window = window
        self.batches: list[tuple[int, float]] = []   # (frames, seconds) of each batch

    def add(self, frames: int, seconds: float) -> None:
        self.batches.append((frames, seconds))

    def seconds_left(self, frames_left: int) -> float | None:
        """Seconds until ``frames_left`` more frames at the recent rate (None: no batch yet)."""
        recent = self.batches[1:][-self.window:] or self.batches
        frames, seconds = sum(f for f, _ in recent), sum(s for _, s in recent)
        return None if frames == 0 else frames_left * seconds / frames


def format_duration(seconds: float | None) -> str:
    """``1h05m``, ``12m30s``, ``45s``; ``?`` when unknown."""
    if seconds is None:
        return "?"
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{secs:02d}s" if minutes \
        else f"{secs}s"


def _batches(env, policy, settings: CollectorSettings, *, frames: int, num_workers: int, device,
             seed: int, stepwise_normalizer=None):
    """Batches of ``settings.frames_per_batch`` frames from a TorchRL collector until
    ``settings.total_frames`` (none if ``frames`` has reached it). The collector takes the
    learner's new weights before each next batch, and is shut down when the generator ends or
    is closed. A ``stepwise_normalizer`` (of ``policy``) learns stepwise while the collector
    collects, from its first batch on, and not while a batch is being used."""
    if frames >= settings.total_frames:
        return
    per_batch = settings.frames_per_batch
    remaining = max(settings.total_frames - frames, per_batch)
    if num_workers > 1:
        collector = start_workers(lambda: MultiSyncCollector(
            [env] * num_workers, policy, frames_per_batch=per_batch, total_frames=remaining,
            policy_device="cpu", env_device="cpu", storing_device=device, cat_results="stack"))
    else:
        env = env if isinstance(env, EnvBase) else env()
        collector = Collector(env, policy, frames_per_batch=per_batch, total_frames=remaining,
                              **collector_devices(env, device))
    collector.set_seed(seed)

    def collecting(on: bool) -> None:
        if stepwise_normalizer is not None:
            stepwise_normalizer.stepwise = on

    try:
        if stepwise_normalizer is not None:
            # A collector runs its policy once when made (to find its outputs): that pass must
            # not join the statistics, so the switch goes on only now. It reaches the workers
            # with the weights.
            collecting(True)
            collector.update_policy_weights_()
        for data in collector:
            collecting(False)  # learning from the batch and evaluating: the buffers' statistics
            yield data
            collecting(True)
            collector.update_policy_weights_()
    finally:
        collecting(False)
        collector.shutdown()


def _shaper_state(reward_shaper) -> dict:
    """What a reward shaper has learnt (its ``state_dict()``, if it has one), else empty."""
    state_dict = getattr(reward_shaper, "state_dict", None)
    return state_dict() if state_dict is not None else {}


def _check_lr_horizon(state: dict, optim, lr_horizon: int, out_dir: Path) -> None:
    """Refuse to resume an annealed run whose learning rate would follow another schedule (its
    decay follows total_frames, which was changed)."""
    stored = state.get("lr_horizon")
    if optim.anneal_lr and stored is not None and stored != lr_horizon:
        raise runs.RunError(
            f"{out_dir} anneals the learning rate to 0 over {stored} frames; going on with "
            f"{lr_horizon} would change its schedule. Keep it with "
            f"ppo.optim.anneal_frames={stored} (the learning rate stays 0 beyond), or start "
            "over in another folder.")


def train_ppo(env, others, learner: AgentPolicy, ppo: PPOConfig, *, out_dir: str | Path,
              final_name: str = "policy.pt", num_workers: int = 1,
              learner_player: int | None = None, device: str = "cpu", evaluate=None,
              seed: int = 0, resume: bool = False, logger=None,
              progress: bool = True, meta: dict | None = None,
              run: runs.Run | None = None, reward_shaper=None) -> dict:
    """Train ``learner`` with PPO while the modules ``others`` play the other group(s).

    ``env`` is a TorchRL env, or a picklable function making one; with ``num_workers > 1`` that
    many processes each run such an env with a copy of all actors (``MultiSyncCollector``). The
    env must give the learner's group its reward. With ``learner_player`` (the learner's index
    in the env's ``winner`` entry) training win rates are logged. ``evaluate(learner) -> dict``
    runs every ``ppo.eval.every`` frames and at the end. Writes ``checkpoint.pt`` atomically
    after every batch, the one before kept as ``checkpoint.prev.pt`` (``resume=True`` continues
    from it; without it a folder holding a checkpoint is refused), and the final policy as
    ``final_name``. A run that has its ``ppo.collector.total_frames`` already trains no further
    batch.

    ``run`` (from :func:`~.runs.claim`, which has checked the folder) replaces ``resume``: it
    holds the checkpoint to go on from and the run's identity, which every checkpoint stores.
    ``reward_shaper(data, frames)`` (e.g. :class:`~.shaping.RewardShaper`) shapes each batch's
    rewards before GAE; its ``summary(data)`` joins the batch's log row, and what it has learnt
    (``state_dict()``, if not empty) the checkpoint. With
    ``ppo.loss.reward_norm=return_std`` the (shaped) rewards are then divided by the running
    std of the discounted return (:mod:`~.reward_norm`; its state is in the checkpoint).

    Each batch logs the mean over all its minibatches of what ``ClipPPOLoss`` returns (losses,
    entropy, KL, clip fraction, ESS, explained variance), the gradient norm and the learning
    rate, beside the training episodes' outcomes.
    """
    out_dir = Path(out_dir)
    meta = check_meta(meta)  # fail now rather than at the final save, hours later
    if run is not None:
        state = run.checkpoint
    elif resume:
        state = runs.read_checkpoint(out_dir)
    elif (out_dir / runs.CHECKPOINT).exists():
        raise runs.RunError(f"{out_dir} holds a training checkpoint: resume=True continues that "
                            "run; to start over, delete it or choose another out_dir")
    else:
        state = None
    group, network = learner.group, learner.network
    keys = dict(action=(group, "action"), sample_log_prob=(group, "action_log_prob"),
                value=(group, "state_value"), reward=(group, "reward"), done=(group, "done"),
                terminated=(group, "terminated"), advantage=(group, "advantage"),
                value_target=(group, "value_target"))
    network.to(device)
    others.requires_grad_(False)
    stepwise = ppo.model.obs_norm_update == "step"
    if stepwise and learner.is_recurrent:
        raise ValueError("ppo.model.obs_norm_update=step needs an MLP learner (the recurrent "
                         "one's value normalises the observations too): use batch")
    # The collector acts with the learner's fused actor (the same bits and weights); the loss
    # keeps the ProbabilisticActor, whose distribution it needs.
    policy = TensorDictSequential(others, learner.acting_module() if learner.is_recurrent
                                  else learner.collection_actor())
    # The entropy is always computed (for the log; closed-form for the Gaussian), and enters
    # the loss only with a positive entropy_coef.
    loss, optim, total_frames = ppo.loss, ppo.optim, ppo.collector.total_frames
    loss_module = ClipPPOLoss(learner.actor, learner.value, clip_epsilon=loss.clip_epsilon,
                              entropy_bonus=True, entropy_coeff=loss.entropy_coef,
                              critic_coeff=loss.value_coef, loss_critic_type="l2",
                              normalize_advantage=True, clip_value=loss.clip_value)
    loss_module.set_keys(**keys)
    # A recurrent value network runs over whole sequences: value and next value in one pass.
    advantage = GAE(gamma=loss.gamma, lmbda=loss.gae_lambda, value_network=learner.value,
                    shifted=learner.is_recurrent)
    advantage.set_keys(**{k: keys[k] for k in ("value", "reward", "done", "terminated",
                                               "advantage", "value_target")})
    optimizer = torch.optim.Adam(network.parameters(), lr=optim.lr, eps=1e-5)
    reward_norm = (ReturnStdNormalizer(loss.gamma, loss.reward_clip)
                   if loss.reward_norm == "return_std" else None)

    # The learning rate decays to 0 over this many frames (with anneal_lr).
    lr_horizon = optim.anneal_frames or total_frames
    frames, history = 0, []
    if state is not None:
        _check_lr_horizon(state, optim, lr_horizon, out_dir)
        network.load_state_dict(state["network"])
        optimizer.load_state_dict(state["optimizer"])
        frames, history = int(state["frames"]), list(state["history"])
        torch.set_rng_state(state["torch_rng"])
        if reward_norm is not None:
            reward_norm.load_state_dict(state["reward_norm"])
        if _shaper_state(reward_shaper):
            reward_shaper.load_state_dict(state["reward_shaper"])
        log.info("resumed from %s at %d frames", out_dir, frames)
        if frames >= total_frames:
            log.info("%s has its %d frames (total_frames=%d): no further training", out_dir,
                     frames, total_frames)
    if logger is not None:
        logger.start_from(history)
    record = run.record() if run is not None else {}

    eval_every = ppo.eval.every
    next_eval = (frames // eval_every + 1) * eval_every
    # The bar's time left is RecentRate's (tqdm's own average includes the collector's start).
    bar = tqdm(total=total_frames, initial=frames, unit="frames", disable=not progress,
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}, {rate_fmt}{postfix}]")
    rate = RecentRate()
    last = time.perf_counter()
    obs_key, next_obs_key = (group, "observation"), ("next", group, "observation")
    # With obs_norm_update=step the actor's normaliser learns at every step of a collection.
    batches = _batches(env, policy, ppo.collector, frames=frames, num_workers=num_workers,
                       device=device, seed=seed + len(history),
                       stepwise_normalizer=network.obs_normalizer if stepwise else None)
    with contextlib.closing(batches), bar:
        for data in batches:
            observations = data.get(obs_key)
            if stepwise:  # what the actor saw, as inputs for the normaliser the loss uses
                stand_ins = network.obs_normalizer.stepwise_stand_ins(observations,
                                                                      data.get(next_obs_key))
            # -- PPO update: GAE over the batch, then epochs of shuffled minibatches ------------
            data = data.reshape(-1, data.shape[-1])
            if reward_shaper is not None:
                data = reward_shaper(data, frames)
            if reward_norm is not None:
                reward_key = ("next", group, "reward")
                data.set(reward_key, reward_norm(data.get(reward_key), data["next", "done"]))
            data = data.select(group, ("next", group), "is_init", ("next", "is_init"),
                               ("next", "done"), ("next", "winner"), strict=False)
            if stepwise:
                for key, stand_in in zip((obs_key, next_obs_key), stand_ins):
                    data.set(key, stand_in.reshape(data.get(key).shape))
            with torch.no_grad(), set_recurrent_mode(learner.is_recurrent):
                advantage(data)
            # MLPs learn from shuffled steps; LSTMs from shuffled whole sequences.
            samples = data if learner.is_recurrent else data.reshape(-1)
            lr = optimizer.param_groups[0]["lr"]
            logged = []
            for _ in range(optim.epochs):
                order = torch.randperm(samples.shape[0], device=samples.device)
                for idx in order.split(max(1, samples.shape[0] // optim.minibatches)):
                    with set_recurrent_mode(learner.is_recurrent):
                        losses = loss_module(samples[idx])
                    total = losses["loss_objective"] + losses["loss_critic"]
                    if loss.entropy_coef > 0:
                        total = total + losses["loss_entropy"]
                    optimizer.zero_grad()
                    total.backward()
                    grad_norm = torch.nn.utils.clip_grad_norm_(network.parameters(),
                                                               optim.max_grad_norm)
                    optimizer.step()
                    logged.append(losses.detach().set("grad_norm", grad_norm.detach()))
            # The normaliser's buffers change only between batches, so PPO's ratios stay exact.
            network.obs_normalizer.update(observations)
            frames += data.numel()
            if optim.anneal_lr:
                for param_group in optimizer.param_groups:
                    param_group["lr"] = optim.lr * max(0.0, 1 - frames / lr_horizon)

            # -- bookkeeping ---------------------------------------------------------------------
            done = data["next", "done"].reshape(-1)
            row = {"frames": frames, "fps": data.numel() / (time.perf_counter() - last),
                   **minibatch_means(logged), "lr": lr, "episodes": int(done.sum())}
            if reward_shaper is not None:
                row.update(reward_shaper.summary(data))
            if reward_norm is not None:
                row["return_std"] = reward_norm.std
            if learner_player is not None and done.any():
                winners = data["next", "winner"].reshape(-1)[done]
                row["train_win_rate"] = (winners == learner_player).float().mean().item()
                row["train_tie_rate"] = (winners == -1).float().mean().item()
                row["train_episode_length"] = done.numel() / max(int(done.sum()), 1)
            if evaluate is not None and (frames >= next_eval or frames >= total_frames):
                row.update({f"eval_{k}": v for k, v in evaluate(learner).items()})
                next_eval = (frames // eval_every + 1) * eval_every
            history.append(row)
            if logger is not None:
                logger.log(row)
            rate.add(data.numel(), time.perf_counter() - last)
            bar.update(data.numel())
            bar.set_postfix(win=f"{row.get('train_win_rate', float('nan')):.2f}",
                            left=format_duration(rate.seconds_left(total_frames - frames)))
            shaper_state = _shaper_state(reward_shaper)
            runs.save_checkpoint({"network": network.state_dict(),
                                  "optimizer": optimizer.state_dict(), "frames": frames,
                                  "history": history, "torch_rng": torch.get_rng_state(),
                                  **({"lr_horizon": lr_horizon} if optim.anneal_lr else {}),
                                  **({"reward_norm": reward_norm.state_dict()}
                                     if reward_norm is not None else {}),
                                  **({"reward_shaper": shaper_state} if shaper_state else {}),
                                  **record}, out_dir)
            last = time.perf_counter()
            if frames >= total_frames:
                break
    final = save_policy(out_dir / final_name, network.cpu(),
                        meta={**meta, "frames": frames, "group": group})
    return {"frames": frames, "history": history, "policy": str(final)}
