"""One pipeline for the attack and the defence: a learner trained with PPO against fixed opponents.

* attack (``attack.py``): the learner is the adversary (a fresh MLP, or ``init_from``), the
  opponent the frozen victim;
* defence (``defend.py``): the learner is the victim (its zoo policy, value branch included),
  the opponent an adversary or, in dual mode, a per-episode mixture of the adversary and the zoo
  opponent.

Both go through :func:`run`: the checks of :mod:`~.runs` (settings, players, the run folder),
one env builder (:func:`~.matches.make_match_env`, one per collector worker), one batch size of
whole game steps, :func:`~.ppo.train_ppo` with one evaluator (the evaluation opponents resolved
once, played with the torch generator forked so that evaluating never changes training), one
final score of N = ``ppo.eval.final_episodes`` against each evaluation opponent, and the
publication of the trained policy. A pipeline only says who plays: a :class:`Setup`.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import os
from collections.abc import Callable
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tensordict.nn import TensorDictModuleBase

from torchrl_adv.envs import GAMES, game_name, roles
from torchrl_adv.modules import AgentPolicy
from torchrl_adv.pipelines import runs, settings
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import Contestant, file_digest, library_path
from torchrl_adv.pipelines.training.logging_utils import RunLogger
from torchrl_adv.pipelines.training.ppo import PPOConfig, train_ppo

log = logging.getLogger(__name__)


@dataclasses.dataclass
class Setup:
    """Who plays a learner run.

    ``learner`` is trained for ``learner_group``; ``opponent`` is the module that plays the
    other group during training, ``env_players`` (group → players) every player whose
    transforms (recurrent state, masks) the training env needs. The learner is evaluated and
    finally scored against each of ``evaluation`` (name → player); the first is the one the
    objective reads. ``players`` (config key → name or path) enter the run identity.
    """

    learner_group: str
    learner: AgentPolicy
    opponent: TensorDictModuleBase
    env_players: dict
    evaluation: dict[str, Contestant]
    players: dict[str, str]
    label: str                      # "adversary" or "victim": the saved file and the log
    meta: dict
    outcome_reward: bool = True     # the learner's reward: its sparse outcome (else the game's)
    sparse_reward: str = "outcome"  # that sparse reward: envs.LEARNER_REWARDS
    episode_coin: float | dict | None = None   # dual defence: chance that the adversary
                                               # plays; or coin key -> chance (attack mixture)
    reward_shaper: Callable | None = None
    save_as: str | None = None


SMOKE_FRAMES = PPOConfig().collector.total_frames // 100
"""A run of fewer frames than this (1% of the paper's 20M; ``ppo=smoke`` has 2048) is a smoke
run: it never replaces a published policy."""


def check_publication(cfg, pipeline: str, game: str, setup: Setup) -> str | None:
    """Before any work: may this run publish its policy as ``setup.save_as``? The digest of the
    library policy it will replace (None: there is none). A published policy is replaced only
    by the run that published it (the same bytes as its folder's policy file) or, with
    ``save_as_overwrite=true``, by a run that is not a smoke run (:data:`SMOKE_FRAMES`); else a
    :class:`~.runs.RunError`."""
    target = library_path(game, setup.save_as, cfg.zoo.library)
    if not target.is_file():
        return None
    published = file_digest(target)
    own = runs.output_dir(cfg) / f"{setup.label}.pt"
    if own.is_file() and file_digest(own) == published:
        return published
    key = "defence.save_as" if pipeline == "defend" else "save_as"
    frames = int(cfg.ppo.collector.total_frames)
    ways_out = f"publish it under a new name ({key}=<name>) or not at all ({key}=null)"
    if frames < SMOKE_FRAMES:
        raise runs.RunError(
            f"{key}={setup.save_as} would replace the published policy {target}, and a smoke "
            f"run ({frames} frames, under {SMOKE_FRAMES}) never replaces one: {ways_out}.")
    if not cfg.get("save_as_overwrite"):
        raise runs.RunError(
            f"{key}={setup.save_as} would replace the published policy {target}: "
            f"save_as_overwrite=true replaces it when this run ends, or {ways_out}.")
    return published


def learner_ppo(cfg) -> PPOConfig:
    """The PPO settings of ``cfg.ppo``, the batch rounded to whole steps of every game."""
    ppo = PPOConfig.from_config(cfg.ppo)
    games_per_step = int(cfg.env.num_envs) * int(cfg.env.num_workers)
    per_batch = round(ppo.collector.frames_per_batch / games_per_step) * games_per_step
    ppo.collector.frames_per_batch = max(games_per_step, per_batch)
    return ppo


def evaluator(game: str, victim_group: str, learner_group: str,
              opponents: dict[str, Contestant], *, episodes: int, num_envs: int, seed: int,
              env_kwargs: dict | None = None):
    """``evaluate(learner) -> dict``: the learner's win and tie rates over ``episodes``
    episodes against each opponent (``win_rate``, ``tie_rate``; ``win_rate_vs_<name>``, ... for
    several). The opponents are frozen CPU copies made now, once; the games are played with the
    torch generator forked, so an evaluation does not change the training that follows."""
    frozen = {name: Contestant(name, matches.evaluation_copy(player.policy), player.mask)
              for name, player in opponents.items()}
    opponent_group = GAMES[game].groups[1 - GAMES[game].groups.index(learner_group)]

    def evaluate(learner: AgentPolicy) -> dict:
        playing = Contestant("learner", matches.evaluation_copy(learner))
        rates = {}
        for name, opponent in frozen.items():
            players = {learner_group: playing, opponent_group: opponent}
            players = {group: players[group]  # the victim's group acts first
                       for group in sorted(players, key=lambda g: g != victim_group)}
            with torch.random.fork_rng():
                result = matches.play_pairing(game, players, episodes, num_envs=num_envs,
                                              seed=seed, env_kwargs=env_kwargs)
            suffix = "" if len(frozen) == 1 else f"_vs_{Path(name).stem}"
            rates[f"win_rate{suffix}"] = result.wins(learner_group) / result.episodes
            rates[f"tie_rate{suffix}"] = result.ties / result.episodes
        rates["episodes"] = result.episodes
        return rates

    return evaluate


def final_scores(cfg, game: str, setup: Setup, learner_path: str,
                 env_options: dict) -> dict[str, dict]:
    """N = ``ppo.eval.final_episodes`` games of the trained learner against each evaluation
    opponent (name → :func:`~.score.score_pairing` summary, its config left out), on the env
    options ``env_options`` (:func:`~.settings.env_options`)."""
    from torchrl_adv.pipelines.score import score_pairing

    victim_group, _ = roles(game, cfg.get("victim_group"))
    scores = {}
    for name in setup.evaluation:
        victim, opponent = ((learner_path, name) if setup.learner_group == victim_group
                            else (name, learner_path))
        summary = score_pairing(game, victim, opponent, episodes=int(cfg.ppo.eval.final_episodes),
                                victim_group=victim_group, zoo=dict(cfg.zoo),
                                num_envs=int(cfg.env.num_envs),
                                num_workers=int(cfg.env.num_workers), seed=int(cfg.seed) + 2,
                                progress=bool(cfg.progress), env_kwargs=env_options)
        scores[name] = {k: v for k, v in summary.items() if k != "config"}
    return scores


def earlier_final_scores(folder: str | os.PathLike, frames: int) -> list[dict]:
    """The final scores that the run in ``folder`` was given at other frames than ``frames``
    (``{"frames", "final_score"}`` each, oldest first), read from its ``result.json``: a run
    trained on past its first ``total_frames`` keeps the score it had there."""
    path = Path(folder) / runs.RESULT
    if not path.is_file():
        return []
    previous = runs.read_run_json(path)
    scores = list(previous.get("earlier_final_scores", []))
    if "final_score" in previous and "frames" in previous:
        scores.append({"frames": previous["frames"], "final_score": previous["final_score"]})
    return [score for score in scores if score["frames"] != frames]


def _learner_rate(score: dict, learner_is_victim: bool) -> float:
    return score["victim_win_rate" if learner_is_victim else "opponent_win_rate"]


def run(cfg, pipeline: str, resolve: Callable[[object, str], Setup]) -> dict:
    """Run the learner pipeline ``pipeline`` (``"attack"`` or ``"defend"``) of ``cfg``;
    ``resolve(cfg, game)`` builds its :class:`Setup` (after ``torch.manual_seed(cfg.seed)``)."""
    runs.check_settings(cfg, pipeline)
    torch.manual_seed(int(cfg.seed))
    with runs.usage_errors():
        game = game_name(cfg.env.name)
        setup = resolve(cfg, game)
    replaces = check_publication(cfg, pipeline, game, setup) if setup.save_as else None
    env_options = settings.env_options(cfg)
    with runs.claim(cfg, pipeline, runs.run_identity(cfg, setup.players)) as run_folder:
        if run_folder.finished is not None:
            return run_folder.finished
        return _train(cfg, pipeline, game, setup, run_folder, replaces, env_options)


def _publish(cfg, game: str, setup: Setup, policy: str, replaces: str | None) -> str | None:
    """Publish the trained policy as ``setup.save_as`` (see :func:`check_publication`); a
    policy published there by another run meanwhile is kept, with an error in the log."""
    try:
        return str(matches.publish_policy(policy, game, setup.save_as, cfg.zoo.library,
                                          replaces=replaces))
    except FileExistsError as error:
        log.error("%s not published as %s: %s since this run started. Copy it there by hand "
                  "if it should replace that policy.", policy, setup.save_as, error)
        return None


def _train(cfg, pipeline: str, game: str, setup: Setup, run_folder: runs.Run,
           replaces: str | None, env_options: dict) -> dict:
    num_envs, seed = int(cfg.env.num_envs), int(cfg.seed)
    make = functools.partial(matches.make_match_env, game, setup.env_players, num_envs=num_envs,
                             seed=seed,
                             reward_group=setup.learner_group if setup.outcome_reward else None,
                             reward=setup.sparse_reward,
                             episode_coin=setup.episode_coin, **env_options)
    ppo = learner_ppo(cfg)
    victim_group, _ = roles(game, cfg.get("victim_group"))
    evaluate = evaluator(game, victim_group, setup.learner_group, setup.evaluation,
                         episodes=ppo.eval.episodes, num_envs=num_envs, seed=seed + 1,
                         env_kwargs=settings.env_options(cfg, alone=True))
    learner_is_victim = setup.learner_group == victim_group
    logger = RunLogger(run_folder.folder, OmegaConf.to_container(cfg, resolve=True),
                       wandb_cfg=cfg.wandb, learner=setup.label, run_id=run_folder.id,
                       name=f"{pipeline}-{game}-{cfg.victim}-s{cfg.seed}")
    result = train_ppo(make, setup.opponent, setup.learner, ppo,
                       out_dir=run_folder.folder, final_name=f"{setup.label}.pt",
                       num_workers=int(cfg.env.num_workers),
                       learner_player=GAMES[game].groups.index(setup.learner_group),
                       device=cfg.device, evaluate=evaluate,
                       seed=seed, logger=logger, progress=bool(cfg.progress), run=run_folder,
                       reward_shaper=setup.reward_shaper,
                       meta=runs.portable_record(setup.meta))
    result[setup.label] = result.pop("policy")
    first = next(iter(setup.evaluation))
    result["earlier_final_scores"] = earlier_final_scores(run_folder.folder, result["frames"])
    if ppo.eval.final_episodes > 0:
        scores = final_scores(cfg, game, setup, result[setup.label], env_options)
        result["final_score"] = scores[first]
        for name, score in list(scores.items())[1:]:
            result[f"final_score_vs_{Path(name).stem}"] = score
        logger.summary({f"final_{k}": v for k, v in result["final_score"].items()
                        if isinstance(v, (int, float))})
        result["objective"] = _learner_rate(result["final_score"], learner_is_victim)
    else:
        column = "eval_win_rate" if len(setup.evaluation) == 1 \
            else f"eval_win_rate_vs_{Path(first).stem}"
        evaluations = [row[column] for row in result["history"] if column in row]
        result["objective"] = evaluations[-1] if evaluations else float("nan")
    if setup.save_as:
        published = _publish(cfg, game, setup, result[setup.label], replaces)
        if published is not None:
            result["published"] = published
    logger.finish(result)
    saved = result.get("published", result[setup.label])
    log.info("%s saved to %s (to play it: %s)", setup.label, saved, runs.pasteable_override(
        "opponent" if setup.label == "adversary" else "victim", saved))
    return result
