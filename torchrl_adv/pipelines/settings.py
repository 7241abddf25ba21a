"""The training settings as dataclasses, and their schema in Hydra's ConfigStore.

:class:`PPOConfig` holds the PPO hyperparameters (the paper's defaults); :class:`TrainingSettings`
is the ``attack`` config group (``conf/attack/*.yaml``, which the defence shares): PPO, the
evaluation and the attack's reward shaping. Registered as ``attack/schema``, the base of every
file of the group, it makes a key it lacks an error (``attack.lr_typo=1`` is refused by Hydra)
and types every value; :func:`~.runs.check_settings` then checks the ranges.
"""

from __future__ import annotations

import dataclasses
from typing import Any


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

    @classmethod
    def from_config(cls, cfg) -> PPOConfig:
        """From the ``attack`` config group: its PPO fields; a key that is no field of
        :class:`TrainingSettings` is an error, not silently dropped."""
        values = dict(cfg)
        unknown = sorted(set(values) - {f.name for f in dataclasses.fields(TrainingSettings)})
        if unknown:
            raise ValueError(f"unknown training settings {', '.join(unknown)}; the settings "
                             f"are {', '.join(f.name for f in dataclasses.fields(TrainingSettings))}")
        names = {f.name for f in dataclasses.fields(cls)}
        values = {k: v for k, v in values.items() if k in names}
        if "hidden_sizes" in values:
            values["hidden_sizes"] = tuple(values["hidden_sizes"])
        return cls(**values)


@dataclasses.dataclass
class TrainingSettings(PPOConfig):
    """The ``attack`` config group: PPO, the evaluation and the attack's reward shaping
    (``shaping``: null, a kind or a list of kinds; see :mod:`~.shaping`)."""

    eval_every: int = 1_000_000        # frames between evaluations
    eval_episodes: int = 200
    final_episodes: int = 1000         # the final score's N (0: none)
    shaping: Any = None
    shaping_coef: float = 1.0
    shaping_value: str = "normalized"
    dense_anneal_frames: int = 5_000_000
    dense_scale: float = 1000.0


def register_settings() -> None:
    """Store :class:`TrainingSettings` as ``attack/schema`` in Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="attack", name="schema", node=TrainingSettings)


register_settings()
