"""Checkpoints of the policy networks the project trains (adversaries, fine-tuned victims).

A checkpoint is a plain dict that ``torch.load(path, weights_only=True)`` can read::

    {"format": CHECKPOINT_FORMAT, "network": "mlp" | "lstm", "obs_dim": int, "act_dim": int,
     "hidden_sizes": [int, ...], "state_dict": {name: tensor}, "meta": {str: str|int|float|bool}}

The meta holds ``obs_clip`` where the network's observation normaliser clips elsewhere than at
the zoo's 5 (``ppo.model.obs_clip``); loading restores it.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import torch

from torchrl_adv.modules.networks import OBS_CLIP, PolicyNetwork, build_network

CHECKPOINT_FORMAT = "torchrl_adv.policy/1"
OBS_CLIP_META = "obs_clip"
_META_TYPES = (str, int, float, bool)
_REQUIRED_KEYS = ("format", "network", "obs_dim", "act_dim", "hidden_sizes", "state_dict", "meta")


class PolicyCheckpointError(ValueError):
    """A file is not a readable policy checkpoint of this project."""


DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)


class DiskFullError(OSError):
    """A file could not be written: the disk (or quota) is full, or a file-size limit was hit."""


def first_non_finite(tensors: Mapping[str, torch.Tensor]) -> str | None:
    """The name of the first floating-point tensor of ``tensors`` holding a NaN or an infinity
    (with how many it holds), or None if all are finite."""
    for name, tensor in tensors.items():
        if tensor.is_floating_point() and not torch.isfinite(tensor).all():
            bad = int((~torch.isfinite(tensor)).sum())
            return f"{name} ({bad} of its {tensor.numel()} values are NaN or infinite)"
    return None


def check_meta(meta: Mapping | None) -> dict:
    """``meta`` as a dict, or a ``TypeError`` if it holds anything but str keys and
    str/int/float/bool values (what a ``weights_only`` load accepts)."""
    meta = dict(meta or {})
    for key, value in meta.items():
        if not isinstance(key, str) or not isinstance(value, _META_TYPES):
            raise TypeError(
                f"checkpoint meta must map str to str/int/float/bool; got {key!r}: {value!r}"
            )
    return meta


def save_policy(path: str | os.PathLike, network: PolicyNetwork,
                meta: Mapping[str, str | int | float | bool] | None = None) -> Path:
    """Write ``network`` and ``meta`` (plain str/int/float/bool values) to ``path`` atomically."""
    meta = check_meta(meta)
    if network.obs_normalizer.clip != OBS_CLIP:
        meta[OBS_CLIP_META] = float(network.obs_normalizer.clip)
    checkpoint = {
        "format": CHECKPOINT_FORMAT,
        "network": network.kind,
        "obs_dim": network.obs_dim,
        "act_dim": network.act_dim,
        "hidden_sizes": list(network.hidden_sizes),
        "state_dict": {key: tensor.detach().cpu().clone()
                       for key, tensor in network.state_dict().items()},
        "meta": meta,
    }
    return atomic_save(checkpoint, path)


def _umask() -> int:
    """The process's umask (reading it means setting it: it is put back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb", **open_kwargs):
    """Open a temporary file beside ``path`` for writing and rename it into place when the
    block ends without error: a crash mid-write never leaves a truncated file at ``path``.
    The file gets the mode ``open`` would give it (0666 less the umask: 0644 under 022).
    A full disk or a file-size limit raises :class:`DiskFullError` naming ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial_name = None
    try:
        descriptor, partial_name = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".",
                                                    suffix=".part")
        with os.fdopen(descriptor, mode, **open_kwargs) as partial:
            os.fchmod(descriptor, 0o666 & ~_umask())
            yield partial
        os.replace(partial_name, path)
    except OSError as error:
        if error.errno not in DISK_FULL_ERRNOS:
            raise
        raise DiskFullError(error.errno, f"could not write {path}: the disk is full or a "
                            f"file-size limit was hit ({error.strerror})") from error
    finally:
        if partial_name is not None:
            Path(partial_name).unlink(missing_ok=True)


def atomic_save(obj, path: str | os.PathLike) -> Path:
    """``torch.save`` ``obj`` to ``path`` atomically (see :func:`atomic_write`). The bytes are
    made in memory first, so that a failed write is reported as the ``OSError`` it is, not as
    torch's ``inline_container`` error."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    with atomic_write(path) as partial:
        partial.write(buffer.getbuffer())
    return Path(path)


def load_policy_checkpoint(path: str | os.PathLike) -> tuple[PolicyNetwork, dict]:
    """Read a checkpoint written by :func:`save_policy`: the network (on CPU) and its meta.

    Raises :class:`PolicyCheckpointError` for a corrupt or foreign file.
    """
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as error:  # torch.load reports damage with many exception types
        raise PolicyCheckpointError(
            f"{path} is not a readable policy checkpoint ({type(error).__name__}: {error})"
        ) from error
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise PolicyCheckpointError(
            f"{path} is not a policy checkpoint of format {CHECKPOINT_FORMAT!r}"
        )
    missing = [key for key in _REQUIRED_KEYS if key not in checkpoint]
    if missing:
        raise PolicyCheckpointError(f"{path} lacks the checkpoint entries {missing}")
    bad = first_non_finite(checkpoint["state_dict"]) \
        if isinstance(checkpoint["state_dict"], Mapping) else None
    if bad is not None:
        raise PolicyCheckpointError(f"{path} holds non-finite weights: {bad}; the policy would "
                                    "act NaN. Use another policy file (or retrain it)")
    try:
        network = build_network(checkpoint["network"], checkpoint["obs_dim"],
                                checkpoint["act_dim"], checkpoint["hidden_sizes"])
        network.load_state_dict(checkpoint["state_dict"])
    except (ValueError, TypeError, RuntimeError) as error:
        raise PolicyCheckpointError(f"{path} holds an inconsistent network: {error}") from error
    network.obs_normalizer.clip = float(checkpoint["meta"].get(OBS_CLIP_META, OBS_CLIP))
    return network, dict(checkpoint["meta"])
