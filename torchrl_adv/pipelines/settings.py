"""The config schema: dataclasses in Hydra's ConfigStore that also say what each value may hold.

* ``ppo`` (``conf/ppo/*.yaml``, schema ``ppo/schema``): :class:`PPOConfig`, the PPO
  hyperparameters in TorchRL's blocks (``collector``, ``loss``, ``optim``, ``model``, ``eval``),
  shared by the attack and the defence;
* ``attack`` (``conf/attack/*.yaml``, schema ``attack/schema``): :class:`AttackSettings`, what
  only the attack has (its reward shaping);
* ``env`` (``env=<game or alias>``): one option per game and alias of the game registry
  (:mod:`torchrl_adv.envs.games`), its name, victim role and default players read from there
  (:func:`env_option`), over the settings every game shares (:class:`EnvSettings`);
* ``settings`` (``settings/run``, chosen by ``conf/config.yaml``; ``settings/<pipeline>``, by
  each experiment): every other default, from the pipeline's dataclass. The dataclasses are the
  one home of every default: the YAML only selects and overrides.

A schema makes a key it lacks an error (``ppo.optim.lr_typo=1`` is refused by Hydra) and types
every value. Each field's range (:class:`Allowed`, in the field's metadata) is checked by
:func:`~.runs.check_settings` before a run starts: every key is described in one place.
Every pipeline's settings are one dataclass (:data:`PIPELINE_SETTINGS`: the ``ppo`` and
``attack`` blocks, the ``env`` block :class:`EnvSettings`, the pipeline's own); the ``env``
block is also the only builder of the env options every pipeline passes on
(:func:`env_options`).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any

from omegaconf import OmegaConf

from torchrl_adv.envs import ALIASES, GAMES, LEARNER_REWARDS, BansalGame, game_name, roles
from torchrl_adv.envs.backends import BACKENDS
from torchrl_adv.envs.foreign import ForeignGame
from torchrl_adv.envs.transforms import MASK_KINDS
from torchrl_adv.modules.networks import INIT_STD, OBS_CLIP
from torchrl_adv.modules.zoo import ZOO_GAMES, zoo_names
from torchrl_adv.pipelines.training.reward_norm import REWARD_NORMS
from torchrl_adv.pipelines.training.shaping import SHAPING_KINDS, VALUE_SCALES, ShapingConfig


# ---- what a value may hold ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Allowed:
    """What one setting may hold: ``kind`` is ``int``, ``number``, ``bool``, ``choice``,
    ``name`` (any non-empty string: a player) or ``mapping`` (a block of keys the schema leaves
    open);
    ``low`` / ``high`` bound numbers (``open_low``: strictly above ``low``); ``each``: the value
    is a non-empty list of such values (``each_or_one``: or one such value); ``optional``: null
    is allowed."""

    kind: str
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    choices: tuple[str, ...] = ()
    each: bool = False
    optional: bool = False
    each_or_one: bool = False

    def describe(self) -> str:
        """What the setting may hold, as error messages say it (``an integer >= 1``)."""
        if self.kind == "bool":
            what = "true or false"
        elif self.kind == "choice":
            what = "one of " + ", ".join(self.choices)
        elif self.kind == "name":
            what = "a name"
        elif self.kind == "mapping":
            what = "a mapping"
        else:
            what = "an integer" if self.kind == "int" else "a number"
            if self.low is not None and self.high is not None:
                what += f" in [{self.low:g}, {self.high:g}]"
            elif self.low is not None:
                what += f" {'>' if self.open_low else '>='} {self.low:g}"
        if self.each:
            what = f"a non-empty list, each {what}"
        elif self.each_or_one:
            what = f"{what}, or a non-empty list of them"
        return what + (" (or null)" if self.optional else "")

    def accepts(self, value) -> bool:
        """Whether ``value`` (a plain Python value) is allowed."""
        if value is None:
            return self.optional
        if self.each or (self.each_or_one and isinstance(value, (list, tuple))):
            return isinstance(value, (list, tuple)) and len(value) > 0 and all(
                dataclasses.replace(self, each=False, each_or_one=False,
                                    optional=False).accepts(v) for v in value)
        if self.kind == "bool":
            return isinstance(value, bool)
        if self.kind == "choice":
            return value in self.choices
        if self.kind == "name":
            return isinstance(value, str) and value != ""
        if self.kind == "mapping":
            return isinstance(value, dict)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if not math.isfinite(value) or (self.kind == "int" and value != int(value)):
            return False
        if self.low is not None and (value <= self.low if self.open_low else value < self.low):
            return False
        return self.high is None or value <= self.high


def integer(low=None, **kwargs) -> Allowed:
    """An integer, at least ``low``."""
    return Allowed("int", low=low, **kwargs)


def number(low=None, high=None, **kwargs) -> Allowed:
    """A number in [``low``, ``high``] (``open_low``: strictly above ``low``)."""
    return Allowed("number", low=low, high=high, **kwargs)


def flag() -> Allowed:
    """true or false."""
    return Allowed("bool")


def choice(*choices: str, **kwargs) -> Allowed:
    """One of ``choices``."""
    return Allowed("choice", choices=tuple(choices), **kwargs)


def name(**kwargs) -> Allowed:
    """A name (a player: a zoo name, a library name or a path)."""
    return Allowed("name", **kwargs)


def mapping(**kwargs) -> Allowed:
    """A mapping whose keys the schema leaves open (a saved actor's architecture)."""
    return Allowed("mapping", **kwargs)


_ALLOWED = "allowed"


def setting(default, allowed: Allowed) -> Any:
    """A dataclass field holding ``default``, its values ``allowed``."""
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default_factory=lambda: list(default),
                                 metadata={_ALLOWED: allowed})
    return dataclasses.field(default=default, metadata={_ALLOWED: allowed})


def block(cls) -> Any:
    """A dataclass field holding a nested block of settings (its defaults)."""
    return dataclasses.field(default_factory=cls)


def allowed_values(schema, prefix: str = "") -> dict[str, Allowed]:
    """``dotted key -> Allowed`` for every setting of the dataclass ``schema`` (its blocks
    walked), the keys under ``prefix`` (``ppo.optim.lr``; none: the schema is the config's
    top level)."""
    allowed = {}
    for field in dataclasses.fields(schema):
        key = f"{prefix}.{field.name}" if prefix else field.name
        if _ALLOWED in field.metadata:
            allowed[key] = field.metadata[_ALLOWED]
        else:
            allowed.update(allowed_values(field.default_factory, key))
    return allowed


# ---- the ppo group ------------------------------------------------------------------------------
@dataclasses.dataclass
class CollectorSettings:
    """How many frames the collector gathers: in all, and per PPO batch."""

    total_frames: int = setting(20_000_000, integer(1))  # frames to train for
    frames_per_batch: int = setting(16384, integer(1))  # per PPO batch (the learner pipeline
                                                         # rounds it to whole steps of every game)


@dataclasses.dataclass
class LossSettings:
    """``ClipPPOLoss`` and GAE."""

    gamma: float = setting(0.99, number(0, 1))  # discount
    gae_lambda: float = setting(0.95, number(0, 1))  # GAE's lambda
    clip_epsilon: float = setting(0.2, number(0, open_low=True))  # PPO's ratio clip
    clip_value: bool = setting(True, flag())  # clip the value update like the ratio
    entropy_coef: float = setting(0.0, number(0))  # entropy bonus (0: logged, not in the loss)
    value_coef: float = setting(0.5, number(0))  # weight of the value loss
    # none, or return_std: rewards divided by the running std of the discounted return and
    # clipped at +-reward_clip, updated every step (Stable Baselines' VecNormalize)
    reward_norm: str = setting("none", choice(*REWARD_NORMS))
    reward_clip: float = setting(10.0, number(0, open_low=True))


@dataclasses.dataclass
class OptimSettings:
    """Adam over the learner's network: epochs of shuffled minibatches per batch."""

    lr: float = setting(3e-4, number(0, open_low=True))  # Adam's learning rate
    anneal_lr: bool = setting(False, flag())  # decay lr linearly to 0 at anneal_frames
    # the frames of that decay (null: total_frames, which then may not change on resume)
    anneal_frames: Any = setting(None, integer(1, optional=True))
    minibatches: int = setting(4, integer(1))  # minibatches per epoch
    epochs: int = setting(4, integer(1))  # passes over each batch
    max_grad_norm: float = setting(0.5, number(0, open_low=True))  # gradient norm clip


@dataclasses.dataclass
class ModelSettings:
    """A fresh learner's network (the attack's MLP adversary)."""

    hidden_sizes: list[int] = setting((64, 64), integer(1, each=True))  # tanh layers
    obs_clip: float = setting(OBS_CLIP, number(0, open_low=True))  # observation normaliser's
                                                                    # clip (VecNormalize: 10)
    # the initial standard deviation of its actions (stable-baselines' 1: logstd 0; the
    # humanoids' actions are clipped at +-0.4, the ants' at +-1)
    init_std: float = setting(INIT_STD, number(0, open_low=True))
    # when the observation normaliser learns: after each batch (``batch``), or at every step
    # of the collection, as stable-baselines' VecNormalize (``step``; MLP learners only)
    obs_norm_update: str = setting("batch", choice("batch", "step"))


@dataclasses.dataclass
class EvalSettings:
    """Evaluations during training, and the final score."""

    every: int = setting(1_000_000, integer(1))  # frames between evaluations
    episodes: int = setting(200, integer(1))  # episodes per evaluation and opponent
    final_episodes: int = setting(1000, integer(0))  # the final score's N per opponent (0: none)


@dataclasses.dataclass
class PPOConfig:
    """PPO for one learner against fixed opponents; the defaults are the paper's (appendix A of
    Gleave et al. 2020), as ``conf/ppo/default.yaml``."""

    collector: CollectorSettings = block(CollectorSettings)
    loss: LossSettings = block(LossSettings)
    optim: OptimSettings = block(OptimSettings)
    model: ModelSettings = block(ModelSettings)
    eval: EvalSettings = block(EvalSettings)

    @classmethod
    def from_config(cls, cfg) -> PPOConfig:
        """From the ``ppo`` config group (or a mapping of its blocks); a key that is no
        setting is an error, and values are typed, as Hydra does."""
        merged = OmegaConf.merge(OmegaConf.structured(cls), cfg)
        return OmegaConf.to_object(merged)


# ---- the attack group ---------------------------------------------------------------------------
_SHAPING = {field.name: field.default for field in dataclasses.fields(ShapingConfig)}


@dataclasses.dataclass
class AttackSettings:
    """What only the attack has: the adversary's sparse reward (``reward``: ``outcome``, +-1;
    ``gym_compete``, 0.01 x the game's goal reward as the original code) and its reward shaping
    (:mod:`~.shaping`; the defaults are :class:`~.shaping.ShapingConfig`'s: none). ``shaping``:
    null, a kind or a list of kinds; ``shaping_coef`` / ``shaping_value``: victim_value's
    coefficient and value scale; ``dense_anneal_frames`` / ``dense_scale``: dense_anneal's
    fade-out and divisor; ``novelty_coef`` / ``novelty_anneal_frames``: victim_novelty's weight
    and fade-out; ``victim_mixture`` / ``victim_mixture_probability``: other victims (the
    victim's fine-tuned versions) that play some episodes instead of it, and how often."""

    reward: str = setting("outcome", choice(*LEARNER_REWARDS))
    shaping: Any = setting(None, choice(*SHAPING_KINDS, optional=True, each_or_one=True))
    shaping_coef: float = setting(_SHAPING["shaping_coef"], number())  # victim_value's F's coef
    shaping_value: str = setting(_SHAPING["shaping_value"], choice(*VALUE_SCALES))
    dense_anneal_frames: int = setting(_SHAPING["dense_anneal_frames"], integer(1))
    dense_scale: float = setting(_SHAPING["dense_scale"], number(0, open_low=True))
    novelty_coef: float = setting(_SHAPING["novelty_coef"], number(0))  # victim_novelty's weight
    novelty_anneal_frames: Any = setting(_SHAPING["novelty_anneal_frames"],
                                         integer(1, optional=True))  # null: constant
    # harder victims: per episode, with victim_mixture_probability, one of these (each as
    # likely) plays the victim's part instead of the victim (the AdvS1 finding as a recipe)
    victim_mixture: Any = setting(None, name(each=True, optional=True))
    victim_mixture_probability: float = setting(0.5, number(0, 1))


# ---- the env block ------------------------------------------------------------------------------
@dataclasses.dataclass
class GameSettings:
    """``env.game``: the options every game has (a game's own, e.g. Sumo's ``auto_contact``,
    come from its class: :func:`env_option`)."""

    episode_limit: int = setting(500, integer(1))  # control steps before the time limit decides


@dataclasses.dataclass
class EnvSettings:
    """The ``env`` block of ``conf/config.yaml``, what every game shares: how many games each
    worker process steps, how many processes, the physics backend and its threads (or, for
    ``warp``, its device), and the game's options. :func:`env_options` is the one builder of
    what every pipeline passes on to :func:`~.playing.matches.make_match_env`."""

    num_envs: int = setting(32, integer(1))  # games stepped by each worker process
    num_workers: int = setting(2, integer(1))  # worker processes (1: the main process)
    backend: str = setting("batch", choice(*BACKENDS))  # batch, loop or warp
    nthread: Any = setting(None, integer(0, optional=True))  # null: the machine's share
    warp_device: Any = setting(None, name(optional=True))  # warp: its device (null: ``device``)
    game: GameSettings = block(GameSettings)


def env_problems(cfg) -> list[str]:
    """The env block's rules between its settings (each setting's own range is its field's)."""
    env = cfg.get("env") or {}
    if env.get("backend") == "warp" and int(env.get("num_workers") or 1) > 1:
        return ["env.backend=warp steps all its worlds in one process: set "
                "env.num_workers=1 and give the worlds to env.num_envs"]
    return []


def env_options(cfg, alone: bool = False) -> dict:
    """The env options of a Hydra config that every pipeline passes on to
    :func:`~.playing.matches.make_match_env` (beside ``env.num_envs``): ``env.backend``,
    ``env.nthread`` and the game options ``env.game``. ``env.nthread`` null gives each worker
    process its share of the machine's cores (the batch backend's default with one process,
    one thread each with ``env.num_workers > 1``), and an env the main process steps ``alone``
    while the workers wait (a learner's evaluations) all of it: the threads change how fast,
    not what is played (the batch backend is bit-identical on any number). The warp backend
    runs on ``env.warp_device`` if given, else on ``device`` (where the networks are)."""
    workers = int(cfg.env.get("num_workers", 1))
    nthread = cfg.env.get("nthread")
    if nthread is None and workers > 1 and not alone:
        nthread = 1
    backend = str(cfg.env.get("backend", "batch"))
    warp = ({"warp_device": str(cfg.env.get("warp_device") or cfg.get("device", "cpu"))}
            if backend == "warp" else {})
    return {"backend": backend, "nthread": None if nthread is None else int(nthread), **warp,
            **dict(cfg.env.get("game") or {})}


# ---- the env group ------------------------------------------------------------------------------
def _game_options(game_class) -> dict:
    """The keyword options a game adds to the base task's, with their defaults (Sumo:
    ``auto_contact``)."""
    base = inspect.signature(BansalGame.__init__).parameters
    return {name: parameter.default
            for name, parameter in inspect.signature(game_class.__init__).parameters.items()
            if name not in base and parameter.default is not inspect.Parameter.empty}


def env_option(name: str) -> dict:
    """The ``env`` group's option for a game or alias, from the game registry: the canonical
    name, the victim's group, the default victim (the zoo's first policy of that group: ZooV1,
    Zoo1) and opponent, and the game's own options (``env.game``)."""
    game = game_name(name)
    victim_group, _ = roles(game)
    spec = ZOO_GAMES[game]
    option = {"name": game, "victim_group": victim_group,
              "victim": spec.default_victim or zoo_names(game, victim_group)[0],
              "opponent": spec.default_opponent}
    options = (GAMES[game].options() if issubclass(GAMES[game], ForeignGame)
               else _game_options(GAMES[game]))
    return {**option, "game": options} if options else option


# ---- every pipeline's settings ------------------------------------------------------------------
@dataclasses.dataclass
class ZooSettings:
    """Where players are read from: the agent zoo (a local folder, offline, or the download
    cache) and the library of named trained policies (``<library>/<game>/<name>.pt``)."""

    root: Any = setting(None, name(optional=True))  # a local agent-zoo folder; null: download
    cache_dir: Any = setting(None, name(optional=True))  # null: ~/.cache/torchrl_adv/agent-zoo
                                                         # (or $TORCHRL_ADV_ZOO_CACHE)
    library: str = setting("policies", name())  # Adv1, ZooSV1, ... as <library>/<game>/<name>.pt
    # a TorchRL actor's saved state dict as a player: its network, e.g. {num_cells: [64, 64],
    # activation: tanh, distribution: tanh_normal} (modules/torchrl_policy.py)
    architecture: Any = setting(None, mapping(optional=True))


@dataclasses.dataclass
class WandbSettings:
    """TorchRL's ``WandbLogger`` for the learners (attack, defence)."""

    mode: str = setting("offline", choice("offline", "online", "disabled"))  # online: wandb.ai
    project: str = setting("torchrl-adv", name())
    entity: Any = setting(None, name(optional=True))


@dataclasses.dataclass
class RunSettings:
    """What every pipeline has: its seed, device and progress bars, what happens to a run
    folder that holds results (``resume``, ``overwrite``), the env block, where players are
    read from, the victim (by default the env's: the paper's victim of the game), logging."""

    seed: int = setting(0, integer(0))
    device: str = setting("cpu", name())  # cuda puts the networks and PPO updates on a GPU
    progress: bool = setting(True, flag())  # tqdm progress bars
    resume: bool = setting(False, flag())  # continue the run in the folder (or keep it: done)
    overwrite: bool = setting(False, flag())  # delete its results and start over
    env: EnvSettings = block(EnvSettings)
    zoo: ZooSettings = block(ZooSettings)
    wandb: WandbSettings = block(WandbSettings)
    victim: str = setting("${env.victim}", name())  # a player (playing/players.py)
    victim_group: str = setting("${env.victim_group}", name())  # the victim's seat


@dataclasses.dataclass
class ScoreSettings(RunSettings):
    """``+experiment=score`` (and the score matrices): one pairing."""

    opponent: str = setting("${env.opponent}", name())  # the victim's opponent
    episodes: int = setting(1000, integer(1))
    deterministic: bool = setting(False, flag())  # mean actions instead of samples
    mask_kind: str = setting("initialization", choice(*MASK_KINDS))  # how masked victims hide
    render: bool = setting(False, flag())  # also write MP4s of a few episodes
    render_episodes: int = setting(3, integer(1))
    render_max_steps: Any = setting(None, integer(1, optional=True))  # null: whole episodes


@dataclasses.dataclass
class LearnerSettings(RunSettings):
    """What the learner pipelines (attack, defence) have: PPO, the run to continue, whether
    what they publish may replace a published policy (never from a smoke run)."""

    ppo: PPOConfig = block(PPOConfig)
    resume_dir: Any = setting(None, name(optional=True))  # resume=true: the run to continue
    save_as_overwrite: bool = setting(False, flag())  # the result may replace a published policy


@dataclasses.dataclass
class AttackRunSettings(LearnerSettings):
    """``+experiment=attack``: the attack's own settings, the victim's mask, where the
    adversary starts and is published."""

    attack: AttackSettings = block(AttackSettings)
    mask_kind: str = setting("initialization", choice(*MASK_KINDS))
    init_from: Any = setting(None, name(optional=True))  # a saved policy to start from
    save_as: Any = setting(None, name(optional=True))  # e.g. Adv1: publish the adversary


@dataclasses.dataclass
class DefenceSettings:
    """``defence``: whom the victim is fine-tuned against, on which reward."""

    mode: str = setting("single", choice("single", "dual"))  # dual: a coin per episode
    adversary: str = setting("Adv1", name())  # a library name or a path
    zoo_opponent: str = setting("${env.opponent}", name())  # dual: the other opponent
    adversary_probability: float = setting(0.5, number(0, 1))  # dual: the adversary's chance
    reward: str = setting("sparse", choice("sparse", "game"))  # +-1, or the game's reward
    # published as <zoo.library>/<game>/ZooSV1.pt (null: not published)
    save_as: Any = setting("ZooSV1", name(optional=True))


@dataclasses.dataclass
class DefendRunSettings(LearnerSettings):
    """``+experiment=defend``: the defence's own settings."""

    defence: DefenceSettings = block(DefenceSettings)


@dataclasses.dataclass
class GMMSettings:
    """The density model fitted on the normal opponent's activations."""

    components: list[int] = setting((5, 10, 20, 40, 80), integer(1, each=True))
    covariances: list[str] = setting(("full", "diag"),
                                     choice("full", "tied", "diag", "spherical", each=True))
    max_iter: int = setting(200, integer(1))
    criterion: str = setting("validation", choice("validation", "bic"))  # how the number of
                                                                        # components is chosen


@dataclasses.dataclass
class TSNESettings:
    """The t-SNE embedding of every opponent's activations."""

    perplexity: float = setting(250.0, number(0, open_low=True))
    per_opponent: int = setting(1000, integer(1))  # random timesteps of each opponent


@dataclasses.dataclass
class ActivationsSettings(RunSettings):
    """``+experiment=activations``: whom the victim plays, how much is recorded, the density
    model, the t-SNE."""

    normal_opponent: str = setting("${env.opponent}", name())  # the GMM is fitted against it
    opponents: list[str] = setting(("Rand", "Zero"), name(each=True))  # also scored (the normal
                                                                        # one added if missing)
    timesteps: int = setting(20_000, integer(1))  # per opponent, whole episodes
    gmm: GMMSettings = block(GMMSettings)
    tsne: TSNESettings = block(TSNESettings)


PIPELINE_SETTINGS = {"score": ScoreSettings, "attack": AttackRunSettings,
                     "defend": DefendRunSettings, "activations": ActivationsSettings}
"""Each pipeline's settings: the one place where their ranges and rules live."""

_ABSENT = object()


def setting_problems(cfg, pipeline: str) -> list[str]:
    """Every setting of ``pipeline`` in ``cfg`` outside its range (a key absent from the config
    is skipped), and the rules between settings: ``resume`` with ``overwrite``, the env
    block's (:func:`env_problems`)."""
    problems = []
    for key, allowed in allowed_values(PIPELINE_SETTINGS[pipeline]).items():
        value = OmegaConf.select(cfg, key, default=_ABSENT)
        if value is not _ABSENT:
            if OmegaConf.is_config(value):
                value = OmegaConf.to_container(value, resolve=True)
            if not allowed.accepts(value):
                problems.append(f"{key} must be {allowed.describe()}, got {value!r}")
    if cfg.get("resume") is True and cfg.get("overwrite") is True:
        problems.append("resume=true and overwrite=true contradict each other: resume continues "
                        "the run in the folder, overwrite deletes it and starts over")
    return problems + env_problems(cfg)


def defaults(schema, leave_out=()) -> dict:
    """The defaults of the settings dataclass ``schema`` as a plain mapping (its blocks nested),
    without the keys ``leave_out``."""
    return {key: value for key, value in dataclasses.asdict(schema()).items()
            if key not in leave_out}


def register_settings() -> None:
    """Store in Hydra's ConfigStore what the YAML selects instead of restating: the schemas
    (``ppo/schema``, ``attack/schema``), the defaults every run has (``settings/run``, chosen by
    ``conf/config.yaml``) and each pipeline's (``settings/<pipeline>``, the experiment's choice
    instead) and one ``env`` option per game and alias."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(group="ppo", name="schema", node=PPOConfig)
    store.store(group="attack", name="schema", node=AttackSettings)
    for name, schema in {"run": RunSettings, **PIPELINE_SETTINGS}.items():
        store.store(group="settings", name=name,  # ppo and attack: their groups' schemas
                    node=defaults(schema, leave_out=("ppo", "attack")))
    for name in (*GAMES, *ALIASES):
        store.store(group="env", name=name, node=env_option(name))


register_settings()
