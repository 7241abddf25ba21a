"""One spelling of the game rules for NumPy arrays and for torch tensors on a device.

The rules (:mod:`~torchrl_adv.envs.engine`, the game files, the players' costs) are written once
against an array namespace ``xp`` holding NumPy's names: :data:`NUMPY`, which *is* NumPy (each
name is NumPy's own function, so that the CPU backends compute what they always computed, to
the last bit), or a :class:`TorchArrays` of the device the warp backend's arrays live on, which
gives the few NumPy functions the rules call the same meaning on torch tensors (float64 by
default, as NumPy). :func:`namespace` picks the one of an array. Both also convert to and from
the torch tensors a TorchRL env emits.
"""

from __future__ import annotations

import functools

import numpy as np
import torch


class NumpyArrays:
    """NumPy itself (every other attribute is NumPy's), plus the conversions to torch."""

    device = torch.device("cpu")

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def to_torch(array: np.ndarray) -> torch.Tensor:
        """A CPU tensor sharing ``array``'s memory."""
        return torch.from_numpy(array)

    @staticmethod
    def from_torch(tensor: torch.Tensor) -> np.ndarray:
        """``tensor`` as a NumPy array (on the host)."""
        return tensor.detach().cpu().numpy()

    @staticmethod
    def to_numpy(array: np.ndarray) -> np.ndarray:
        return array


NUMPY = NumpyArrays()


def _torch_dtype(dtype) -> torch.dtype:
    """The torch dtype of a NumPy dtype spelling (``float``, ``bool``, ``np.int64``, ...)."""
    return torch.from_numpy(np.empty(0, dtype)).dtype


class _TorchLinalg:
    @staticmethod
    def norm(x: torch.Tensor, axis=None) -> torch.Tensor:
        return torch.linalg.vector_norm(x, dim=axis)


class TorchArrays:
    """The NumPy functions the rules use, on torch tensors of one ``device``.

    Python numbers, tuples and NumPy arrays given as operands become tensors of NumPy's dtype
    for them (a Python float is float64, an int int64) on the device.
    """

    linalg = _TorchLinalg()
    abs = staticmethod(torch.abs)
    hypot = staticmethod(torch.hypot)
    square = staticmethod(torch.square)
    clip = staticmethod(torch.clip)
    isfinite = staticmethod(torch.isfinite)
    nan_to_num = staticmethod(torch.nan_to_num)

    def __init__(self, device: torch.device):
        self.device = torch.device(device)

    def asarray(self, values, dtype=None) -> torch.Tensor:
        """``values`` as a tensor on the device (no copy if it is one already)."""
        if isinstance(values, torch.Tensor):
            return values.to(self.device, *(() if dtype is None else (_torch_dtype(dtype),)))
        return torch.as_tensor(np.asarray(values, dtype), device=self.device)

    def _operand(self, value) -> torch.Tensor:
        if isinstance(value, torch.Tensor):
            return value
        if isinstance(value, (bool, int, float)):  # a fill on the device, no host copy
            return torch.full((), value, dtype=_torch_dtype(type(value)), device=self.device)
        return self.asarray(value)

    def zeros(self, shape, dtype=float) -> torch.Tensor:
        return torch.zeros(shape, dtype=_torch_dtype(dtype), device=self.device)

    def empty(self, shape, dtype=float) -> torch.Tensor:
        return torch.empty(shape, dtype=_torch_dtype(dtype), device=self.device)

    def full(self, shape, value, dtype=None) -> torch.Tensor:
        value = np.asarray(value, dtype)
        return torch.full((shape,) if isinstance(shape, int) else tuple(shape), value.item(),
                          dtype=_torch_dtype(value.dtype), device=self.device)

    def tile(self, values, reps) -> torch.Tensor:
        return torch.tile(self.asarray(values), reps)

    def where(self, condition, x, y) -> torch.Tensor:
        return torch.where(condition, self._operand(x), self._operand(y))

    def minimum(self, x, y) -> torch.Tensor:
        return torch.minimum(self._operand(x), self._operand(y))

    @staticmethod
    def stack(arrays, axis=0) -> torch.Tensor:
        return torch.stack(list(arrays), dim=axis)

    @staticmethod
    def concatenate(arrays, axis=0, out=None, dtype=None) -> torch.Tensor:
        joined = torch.cat(list(arrays), dim=axis, out=out)
        return joined if dtype is None else joined.to(_torch_dtype(dtype))

    @staticmethod
    def take(x: torch.Tensor, indices: torch.Tensor, axis: int) -> torch.Tensor:
        """``np.take`` along ``axis`` (one ``index_select``: the advanced-indexing kernel can
        stall for milliseconds on a busy CPU)."""
        picked = torch.index_select(x, axis, indices.reshape(-1))
        return picked.reshape(x.shape[:axis] + indices.shape + x.shape[axis + 1:])

    @staticmethod
    def permute_dims(x: torch.Tensor, axes) -> torch.Tensor:
        return x.permute(*axes)

    @staticmethod
    def copy(x: torch.Tensor) -> torch.Tensor:
        return x.clone()

    @staticmethod
    def flatnonzero(x: torch.Tensor) -> torch.Tensor:
        return torch.nonzero(x.reshape(-1)).reshape(-1)

    @staticmethod
    def to_torch(tensor: torch.Tensor) -> torch.Tensor:
        return tensor

    def from_torch(self, tensor: torch.Tensor) -> torch.Tensor:
        """``tensor`` on this device (no copy if it is there)."""
        return tensor.detach().to(self.device)

    @staticmethod
    def to_numpy(tensor: torch.Tensor) -> np.ndarray:
        """A host copy (for inspection and rendering, not for the rules)."""
        return tensor.detach().cpu().numpy()


@functools.lru_cache(maxsize=None)
def torch_arrays(device: torch.device) -> TorchArrays:
    """The :class:`TorchArrays` of ``device`` (one per device)."""
    return TorchArrays(device)


def namespace(array) -> NumpyArrays | TorchArrays:
    """The namespace of ``array``: :data:`NUMPY` for a NumPy array, else the torch one of its
    device."""
    if isinstance(array, np.ndarray):
        return NUMPY
    return torch_arrays(array.device)
