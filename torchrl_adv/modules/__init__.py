"""Agent-zoo registry, policy networks and TensorDict policies (zoo agents, baselines, trained)."""

from torchrl_adv.modules.checkpoints import (
    CHECKPOINT_FORMAT,
    PolicyCheckpointError,
    atomic_save,
    atomic_write,
    check_meta,
    load_policy_checkpoint,
    save_policy,
)
from torchrl_adv.modules.networks import (
    LstmPolicyNetwork,
    MlpPolicyNetwork,
    RunningNormalizer,
    build_network,
)
from torchrl_adv.modules.policies import (
    BASELINE_NAMES,
    AgentPolicy,
    SeatMismatchError,
    load_zoo_network,
    make_policy,
    make_trainable_policy,
    make_trainable_policy_for,
    role_mismatch,
    wrap_network,
)
from torchrl_adv.modules.zoo import (
    ZOO_GAMES,
    ZOO,
    ZooDownloadError,
    ZooFileError,
    get_game,
    get_zoo_entry,
    resolve_zoo_file,
    zoo_names,
)

__all__ = [
    "BASELINE_NAMES",
    "CHECKPOINT_FORMAT",
    "ZOO_GAMES",
    "ZOO",
    "AgentPolicy",
    "LstmPolicyNetwork",
    "MlpPolicyNetwork",
    "PolicyCheckpointError",
    "RunningNormalizer",
    "SeatMismatchError",
    "ZooDownloadError",
    "ZooFileError",
    "atomic_save",
    "atomic_write",
    "build_network",
    "check_meta",
    "get_game",
    "get_zoo_entry",
    "load_policy_checkpoint",
    "load_zoo_network",
    "make_policy",
    "make_trainable_policy",
    "make_trainable_policy_for",
    "resolve_zoo_file",
    "role_mismatch",
    "save_policy",
    "wrap_network",
    "zoo_names",
]
