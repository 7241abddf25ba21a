"""The config: the ppo and attack groups are their schemas' defaults and every key is checked;
the env group is the game registry's, one option per game and alias."""

from __future__ import annotations

import dataclasses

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
    assert len(ppo) == 23 and len(attack) == 10
    schema = {pipeline: set(settings.allowed_values(cls))
              for pipeline, cls in settings.PIPELINE_SETTINGS.items()}
    assert ppo | attack <= schema["attack"]
    assert ppo <= schema["defend"]


def flat(mapping, prefix=""):
    """A nested mapping's leaves by dotted key."""
    leaves = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        leaves.update(flat(value, f"{name}.") if isinstance(value, dict) and value
                      else {name: value})
    return leaves


@pytest.mark.parametrize("pipeline", list(settings.PIPELINE_SETTINGS))
def test_each_pipeline_composes_its_schemas_defaults(pipeline):
    """``+experiment=<pipeline>`` composes every default of the pipeline's dataclass
    (settings.PIPELINE_SETTINGS), unresolved: interpolations such as ``${env.victim}`` too."""
    cfg = OmegaConf.to_container(composed(f"+experiment={pipeline}"))
    schema = flat(dataclasses.asdict(settings.PIPELINE_SETTINGS[pipeline]()))
    assert {key: flat(cfg).get(key, "<absent>") for key in schema} == schema


def test_the_yaml_only_selects_and_overrides():
    """No YAML file restates a schema's default: the dataclasses of settings.py are the one
    home of every default (a value in a YAML file differs from the schema's)."""
    defaults = {}
    for schema in settings.PIPELINE_SETTINGS.values():
        defaults |= flat(dataclasses.asdict(schema()))
    restated = {}
    for path in sorted((REPO / "conf").rglob("*.yaml")):
        group = path.parent.relative_to(REPO / "conf").parts
        prefix = f"{group[0]}." if group and group[0] in ("ppo", "attack") else ""
        written = OmegaConf.to_container(OmegaConf.load(path))
        for key, value in flat({k: v for k, v in written.items()
                                if k not in ("defaults", "hydra")}, prefix).items():
            if key in defaults and value == defaults[key]:
                restated[f"{path.relative_to(REPO)}: {key}"] = value
    assert restated == {}
    assert OmegaConf.to_container(OmegaConf.load(REPO / "conf/ppo/default.yaml")) == {
        "defaults": ["schema", "_self_"]}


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


def test_an_env_the_main_process_steps_alone_gets_every_thread():
    """A learner's evaluations play in the main process while its two workers wait: there the
    batch backend gets the machine (its default threads), not a worker's one thread; the
    results are the same on any number (tests/test_backends.py: bit-identical on 1 and 2)."""
    cfg = composed("+experiment=attack_ysnp")
    assert cfg.env.num_workers == 2 and cfg.env.nthread is None
    assert settings.env_options(cfg)["nthread"] == 1
    assert settings.env_options(cfg, alone=True)["nthread"] is None
    cfg.env.nthread = 1  # a choice of the user's is kept
    assert settings.env_options(cfg, alone=True)["nthread"] == 1
