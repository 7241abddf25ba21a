"""The config: the ppo and attack groups are their schemas' defaults and every key is checked;
the env group is the game registry's, one option per game and alias."""

from __future__ import annotations

import pytest
from conftest import REPO
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_adv.envs import ALIASES
from torchrl_adv.pipelines import runs, settings
from torchrl_adv.pipelines.settings import AttackSettings, PPOConfig


def composed(*overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        return compose("config", overrides=list(overrides))


def dotted(mapping, prefix):
    """The dotted keys of a nested mapping's leaves."""
    keys = set()
    for key, value in mapping.items():
        name = f"{prefix}.{key}"
        keys |= dotted(value, name) if isinstance(value, dict) else {name}
    return keys


def test_the_paper_settings_are_the_schemas_defaults():
    cfg = composed("+experiment=attack_ysnp")
    assert PPOConfig.from_config(cfg.ppo) == PPOConfig()
    assert OmegaConf.to_object(cfg.attack) == AttackSettings()
    paper = PPOConfig()
    assert (paper.collector.total_frames, paper.collector.frames_per_batch, paper.optim.lr,
            paper.optim.minibatches, paper.optim.epochs) == (20_000_000, 16384, 3e-4, 4, 4)


def test_every_ppo_and_attack_setting_is_range_checked():
    cfg = composed("+experiment=attack_ysnp")
    ppo = dotted(OmegaConf.to_container(cfg.ppo), "ppo")
    attack = dotted(OmegaConf.to_container(cfg.attack), "attack")
    assert len(ppo) == 21 and len(attack) == 10
    schema = {pipeline: set(settings.allowed_values(cls))
              for pipeline, cls in settings.PIPELINE_SETTINGS.items()}
    assert ppo | attack <= schema["attack"]
    assert ppo <= schema["defend"]


@pytest.mark.parametrize("pipeline", ["score", "attack", "defend", "activations"])
def test_each_pipelines_schema_has_the_defaults_of_its_yaml(pipeline):
    """The schema's defaults (settings.PIPELINE_SETTINGS) are those the YAML composes, for
    every key the YAML holds: the two cannot drift apart."""
    cfg = composed(f"+experiment={pipeline}")
    schema = OmegaConf.structured(settings.PIPELINE_SETTINGS[pipeline])
    differ = {}
    for key in (key.lstrip(".") for key in dotted(OmegaConf.to_container(schema), "")):
        default, value = OmegaConf.select(schema, key), OmegaConf.select(cfg, key, default=None)
        if OmegaConf.is_config(value):
            value, default = OmegaConf.to_container(value), OmegaConf.to_container(default)
        if value is not None and value != default:
            differ[key] = (default, value)
    assert differ == {}


@pytest.mark.parametrize("game,victim_group,victim,opponent,game_options", [
    ("you_shall_not_pass", "runner", "ZooV1", "ZooO1", {}),
    ("kick_and_defend", "kicker", "ZooV1", "ZooO1", {}),
    ("sumo_humans", "player_0", "Zoo1", "Zoo1", {"auto_contact": True}),
    ("sumo_ants", "player_0", "Zoo1", "Zoo1", {"auto_contact": True}),
    ("run_to_goal_humans", "player_0", "Zoo1", "Zoo1", {}),
    ("run_to_goal_ants", "player_0", "Zoo1", "Zoo1", {}),
])
def test_each_game_and_its_alias_pick_the_registry_s_roles_and_players(
        game, victim_group, victim, opponent, game_options):
    names = [game, *(alias for alias, target in ALIASES.items() if target == game)]
    for name in names:
        env = composed("+experiment=score", f"env={name}").env
        assert (env.name, env.victim_group, env.victim, env.opponent) == \
            (game, victim_group, victim, opponent), name
        assert OmegaConf.to_container(env.game) == {"episode_limit": 500, **game_options}
        assert (env.num_envs, env.num_workers) == (32, 2)  # shared by every game


def test_the_per_game_experiments_pick_their_game():
    for experiment, game in (("attack_ysnp", "you_shall_not_pass"),
                             ("attack_kad", "kick_and_defend"), ("defend_kad", "kick_and_defend"),
                             ("attack_sumo_ants", "sumo_ants")):
        cfg = composed(f"+experiment={experiment}")
        assert cfg.env.name == game and cfg.victim == cfg.env.victim, experiment
