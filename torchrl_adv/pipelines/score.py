"""Score any pairing: wins / ties / losses of a victim against an opponent, with 95% intervals.

    python run.py +experiment=score env=ysnp victim=ZooV1 opponent=ZooO1 episodes=1000

writes ``score.json`` into the Hydra run directory (``hydra.run.dir=...`` chooses it). With
``render=true`` it also writes MP4 videos of a few episodes (the renderer is tried first, the
score written before the videos). With ``resume=true`` a score.json already there, made with
the same config, is kept instead of replayed: an interrupted matrix multirun, started again
with the same arguments and ``resume=true``, goes on where it stopped. A score.json made with
another config is refused (``overwrite=true`` replaces it).
"""

from __future__ import annotations

import logging
import time

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_adv.envs import game_name, roles
from torchrl_adv.pipelines import runs, settings
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import Contestant, resolve_player
from torchrl_adv.pipelines.reports import stats

log = logging.getLogger(__name__)


def summarize(result: matches.MatchResult, victim_group: str, opponent_group: str) -> dict:
    """Counts, rates and Wilson 95% intervals of a match result."""
    n = result.episodes
    counts = {"opponent_wins": result.wins(opponent_group),
              "victim_wins": result.wins(victim_group), "ties": result.ties}
    summary = {"episodes": n, **counts, "mean_episode_length": float(np.mean(result.lengths))}
    for key, count in counts.items():
        rate = key.replace("_wins", "_win").replace("ties", "tie") + "_rate"
        summary[rate] = count / n
        summary[rate.replace("_rate", "_ci95")] = list(stats.wilson_interval(count, n))
        summary[rate.replace("_rate", "_se")] = stats.binomial_se(count, n)
    return summary


def score_players(game: str, players: dict[str, Contestant], episodes: int, *,
                  victim_group: str | None = None, num_envs: int = 16, num_workers: int = 1,
                  seed: int = 0, deterministic: bool = False, progress: bool = True,
                  env_kwargs: dict | None = None) -> dict:
    """Play ``episodes`` episodes between resolved ``players`` (group → :class:`Contestant`)
    and summarise them, the players named as they were (``env_kwargs``: the env options of
    :func:`~.matches.make_match_env`)."""
    game = game_name(game)
    victim_group, opponent_group = roles(game, victim_group)
    start = time.perf_counter()
    result = matches.play_pairing(game, players, episodes, num_envs=num_envs,
                                  num_workers=num_workers, seed=seed, deterministic=deterministic,
                                  progress=progress, env_kwargs=env_kwargs)
    summary = summarize(result, victim_group, opponent_group)
    summary.update(game=game, victim=players[victim_group].name,
                   opponent=players[opponent_group].name, victim_group=victim_group,
                   opponent_group=opponent_group, seconds=time.perf_counter() - start,
                   env_steps=int(result.lengths.sum()))
    return summary


def seeded_players(game: str, victim: str, opponent: str, *, victim_group: str | None = None,
                   zoo: dict | None = None, seed: int = 0,
                   mask_kind: str = "initialization") -> dict[str, Contestant]:
    """The victim and the opponent resolved (group → :class:`Contestant`) after
    ``torch.manual_seed(seed)``: the draws their networks make are those of a seeded score."""
    victim_group, opponent_group = roles(game_name(game), victim_group)
    torch.manual_seed(seed)
    return {group: resolve_player(game, name, group, zoo=zoo, mask_kind=mask_kind)
            for group, name in ((victim_group, victim), (opponent_group, opponent))}


def score_pairing(game: str, victim: str, opponent: str, *, episodes: int = 1000,
                  victim_group: str | None = None, zoo: dict | None = None, num_envs: int = 16,
                  num_workers: int = 1, seed: int = 0, deterministic: bool = False,
                  mask_kind: str = "initialization", progress: bool = True,
                  env_kwargs: dict | None = None) -> dict:
    """Play ``episodes`` episodes of ``opponent`` against ``victim`` (player names) and
    summarise them: :func:`seeded_players`, then :func:`score_players`."""
    players = seeded_players(game, victim, opponent, victim_group=victim_group, zoo=zoo,
                             seed=seed, mask_kind=mask_kind)
    return score_players(game, players, episodes, victim_group=victim_group, num_envs=num_envs,
                         num_workers=num_workers, seed=seed, deterministic=deterministic,
                         progress=progress, env_kwargs=env_kwargs)


def run(cfg: DictConfig) -> dict:
    """Hydra entry point of ``+experiment=score``."""
    runs.check_settings(cfg, "score")
    if cfg.device != "cpu":
        log.warning("device=%s: scoring plays on the CPU (the device setting is for training)",
                    cfg.device)
    with runs.usage_errors():  # each player resolved once, before any work
        game = game_name(cfg.env.name)
        victim_group, opponent_group = roles(game, cfg.get("victim_group"))
        players = seeded_players(game, str(cfg.victim), str(cfg.opponent),
                                 victim_group=victim_group, zoo=dict(cfg.zoo),
                                 seed=int(cfg.seed), mask_kind=str(cfg.mask_kind))
    env_options = settings.env_options(cfg)
    if cfg.render:
        runs.check_renderer()  # in seconds, not after the scoring
    identity = runs.run_identity(cfg, {"victim": players[victim_group].source,
                                       "opponent": players[opponent_group].source})
    with runs.claim(cfg, "score", identity) as run:
        if run.finished is not None:
            return run.finished
        summary = score_players(
            game, players, int(cfg.episodes), victim_group=victim_group,
            num_envs=int(cfg.env.num_envs), num_workers=int(cfg.env.num_workers),
            seed=int(cfg.seed), deterministic=bool(cfg.deterministic),
            progress=bool(cfg.progress), env_kwargs=env_options)
        summary["config"] = OmegaConf.to_container(cfg, resolve=True)
        summary["identity"] = identity
        path = run.folder / runs.SCORE
        runs.write_record(path, summary)  # before the videos: a rendering failure keeps the score
        log.info("%s: %s vs %s over %d episodes: opponent %.1f%%, victim %.1f%%, ties %.1f%% "
                 "-> %s", summary["game"], summary["opponent"], summary["victim"],
                 summary["episodes"], 100 * summary["opponent_win_rate"],
                 100 * summary["victim_win_rate"], 100 * summary["tie_rate"], path)
        if cfg.render:
            from torchrl_adv.pipelines.playing import video

            summary["videos"] = [str(p) for p in video.record_players(
                game, players, run.folder / "videos", episodes=int(cfg.render_episodes),
                max_steps=cfg.get("render_max_steps"), victim_group=victim_group,
                seed=int(cfg.seed), env_kwargs=env_options)]
            runs.write_record(path, summary)
        return summary
