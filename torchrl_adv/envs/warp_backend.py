"""The ``"warp"`` physics backend: all scenes as the worlds of one MuJoCo Warp simulation.

MuJoCo Warp (``mujoco_warp``, the ``gpu`` extra) runs the compiled ``MjModel`` — legacy capsule
inertia, RK4, timestep and contact sensors as compiled — for ``nworld = nsim`` worlds at once,
on a GPU (``"cuda:N"``) or, slowly, on Warp's CPU device (``"cpu"``; what CI tests). What the
engine reads is what MuJoCo itself gives:

* the contact sensors of the touch rules and the accelerometer of
  :func:`~torchrl_adv.envs.fidelity.add_contact_force_sensor` are MuJoCo Warp sensors; as in
  MuJoCo, the accelerometer makes the forward pass at the start of every substep run
  ``rne_postconstraint``, so ``cfrc_ext`` after a control step is that of the start of its last
  substep, and the other derived quantities are those of the last RK4 stage;
* its arrays are float32 (the engine's state matrix is float64, on the device): the worlds
  follow the ``"batch"`` backend under the same solver to float32 precision for the first
  steps, then drift apart as chaotic contact dynamics do (``tests/test_warp_backend.py``);
* it has no PGS solver: a scene must be built with ``solver="Newton"`` or ``"CG"``
  (Hydra: ``+env.game.solver=Newton``); its other options (iterations, tolerance) are the
  scene's.

Where the arrays live: everywhere on the device. :meth:`WarpBackend.bind` gives torch tensors
that are MuJoCo Warp's own arrays (``wp.to_torch``, zero-copy), and the engine runs the game
rules, observations and rewards on them in torch (:mod:`torchrl_adv.envs.arrays`); controls
come in as device tensors. What crosses to the host per control step is a few scalars (whether
any world met a bad state or overflowed; whether any ended unstable; whether the actions are
finite) and, for the worlds to reset, their done flags: resets draw their noise and placement on the host from each world's own
``RandomState`` (the same random streams as the CPU backends) and upload the new states
(``nq + nv`` floats per reset world, plus the ring radius in Sumo). The backend's own device
work (writing states and controls, the bad-state test) is torch on MuJoCo Warp's arrays; the
control step and the forward pass are replayed as Warp graphs once captured.

MuJoCo Warp neither checks for bad states nor resets a world that meets one, as ``mj_step``
does. After each control step this backend counts a world whose ``qpos``, ``qvel`` or ``qacc``
is non-finite or beyond ``mjMAXVAL`` (MuJoCo's test), or whose contacts or constraints
overflowed the arrays sized here, as one bad state, and puts it back at the model's reset
state; the engine then ends its episode with no winner.
"""

from __future__ import annotations

import importlib
import warnings

import mujoco
import numpy as np
import torch
from dm_control import mjcf

from torchrl_adv.envs.backends import PhysicsBackend

INSTALL_HINT = "pip install torchrl-adv[gpu]"
# Contacts per world (pooled over the worlds) and constraint rows per world: the scenes meet
# at most ~15 contacts and ~50 rows (two humanoids and a ball, random play), so 4x margin.
NCONMAX, NJMAX = 64, 256
EAGER_RUNS = 2  # runs of a MuJoCo Warp call before it is captured as a graph


def import_mujoco_warp():
    """``(warp, mujoco_warp)``, or an ImportError that says how to install them."""
    try:
        return importlib.import_module("warp"), importlib.import_module("mujoco_warp")
    except ImportError as error:
        raise ImportError(f"the warp backend needs MuJoCo Warp, which is not installed "
                          f"({error}): {INSTALL_HINT}") from error


def warp_device_name(device: str | torch.device | None) -> str:
    """The Warp device for ``device`` (``"cpu"``, ``"cuda"``, ``"cuda:N"``; None: a GPU where
    there is one, else the CPU); a clear error for a CUDA device this machine lacks."""
    wp, _ = import_mujoco_warp()
    if device is None:
        return str(wp.get_preferred_device())
    parsed = torch.device(device)
    if parsed.type == "cpu":
        return "cpu"
    if parsed.type != "cuda":
        raise ValueError(f"warp_device must be cpu, cuda or cuda:<index>, got {device!r}")
    count = wp.get_cuda_device_count()
    index = 0 if parsed.index is None else parsed.index
    if index >= count:
        raise RuntimeError(
            f"warp_device={device}, but Warp finds {count} CUDA device(s)"
            + ("" if count else " (no NVIDIA driver, or CUDA_VISIBLE_DEVICES hides the GPUs)")
            + ": use warp_device=cpu, or a machine with a GPU.")
    return f"cuda:{index}"


class WarpBackend(PhysicsBackend):
    """All scenes as the ``nworld = nsim`` worlds of one MuJoCo Warp simulation.

    Args:
        scene: a compiled scene (its model goes to the device; solver Newton or CG).
        nsim: number of scenes (worlds).
        device: Warp device (see :func:`warp_device_name`).
        nconmax: contacts per world, pooled over all worlds.
        njmax: constraint rows per world.
    """

    name = "warp"

    def __init__(self, scene: mjcf.Physics, nsim: int, device: str | None = None,
                 nconmax: int = NCONMAX, njmax: int = NJMAX):
        self.wp, self.mjw = import_mujoco_warp()
        self.scene, self.model, self.nsim = scene, scene.model.ptr, nsim
        if self.model.opt.solver == mujoco.mjtSolver.mjSOL_PGS:
            raise ValueError("the warp backend has no PGS solver (MuJoCo Warp has Newton and "
                             "CG): build the game with solver='Newton' (Hydra: "
                             "+env.game.solver=Newton)")
        self.device = warp_device_name(device)
        self.nconmax, self.njmax = nconmax, njmax
        self.on_cpu = self.device == "cpu"
        with self.wp.ScopedDevice(self.device):
            self.wmodel = self.mjw.put_model(self.model)
            self.wdata = self.mjw.make_data(self.model, nworld=nsim, nconmax=nconmax,
                                            njmax=njmax)
        self._tensors: dict[str, torch.Tensor] = {}  # the device arrays, zero-copy
        self._fields: dict[str, torch.Tensor] = {}  # what bind gives: (nsim, *MjData shape)
        self._model_fields: dict[str, np.ndarray] = {}  # per-scene model fields (host, exact)
        self._qpos, self._qvel = self._tensor("qpos"), self._tensor("qvel")
        self._errors = torch.zeros(nsim, dtype=torch.int64, device=self._qpos.device)
        self._overflow_warned = False
        self._graphs: dict[tuple, object] = {}  # captured MuJoCo Warp calls, by what they do
        self._eager_runs: dict[tuple, int] = {}
        self._qacc, self._ctrl = self._tensor("qacc"), self._tensor("ctrl")
        self._warmstart = self._tensor("qacc_warmstart")
        self._qpos[:] = torch.as_tensor(self.model.qpos0, dtype=torch.float32)
        self._forward()

    # ---- arrays ------------------------------------------------------------------------------
    def _tensor(self, name: str) -> torch.Tensor:
        """``(nsim, -1)`` torch view of MuJoCo Warp's data array ``name`` (zero-copy)."""
        if name not in self._tensors:
            array = getattr(self.wdata, name)
            self._tensors[name] = self.wp.to_torch(array).reshape(self.nsim, -1)
        return self._tensors[name]

    def bind(self, names):
        """Torch tensors on the device that are MuJoCo Warp's arrays (float32, zero-copy)."""
        for name in names:
            if name not in self._fields:
                shape = (self.nsim, *getattr(self.scene.data.ptr, name).shape)
                self._fields[name] = self._tensor(name).reshape(shape)
        return {name: self._fields[name] for name in names}

    def _forward(self, ids: torch.Tensor | None = None) -> None:
        """``mj_forward`` of the worlds ``ids`` (all by default): MuJoCo Warp computes every
        world, so the bound fields of the others are put back as they were."""
        keep = None
        if ids is not None:
            others = torch.ones(self.nsim, dtype=torch.bool, device=self._qpos.device)
            others[ids] = False
            keep = {name: self._tensors[name][others] for name in self._fields}
        self._run(("forward",), lambda: self.mjw.forward(self.wmodel, self.wdata))
        if keep is not None:
            for name, values in keep.items():
                self._tensors[name][others] = values

    def _run(self, key: tuple, calls) -> None:
        """Run ``calls()`` (MuJoCo Warp calls on the device) after the torch work before it:
        eagerly the first times (the first loads the kernels), then as a Warp graph captured
        once and replayed (on the CPU too: the Python launch overhead of the solver's
        iterations goes, the numbers stay the same to the last bit). A capture costs about
        three eager runs, so a call made only once or twice is never captured."""
        if not self.on_cpu:
            torch.cuda.synchronize(self.device)
        with self.wp.ScopedDevice(self.device):
            if key in self._graphs:
                self.wp.capture_launch(self._graphs[key])
            elif self._eager_runs.get(key, 0) >= EAGER_RUNS:
                with self.wp.ScopedCapture(force_module_load=False) as capture:
                    calls()
                self._graphs[key] = capture.graph
                self.wp.capture_launch(capture.graph)
            else:
                calls()
                self._eager_runs[key] = self._eager_runs.get(key, 0) + 1
            self.wp.synchronize_device(self.device)

    # ---- the interface -----------------------------------------------------------------------
    def set_state(self, ids, qpos, qvel):
        """As the base class; ``qpos``/``qvel`` may be host arrays (uploaded) or tensors."""
        rows = torch.as_tensor(np.asarray(ids, dtype=np.int64), device=self._qpos.device)
        self._qpos[rows] = torch.as_tensor(qpos, dtype=torch.float32, device=rows.device)
        self._qvel[rows] = torch.as_tensor(qvel, dtype=torch.float32, device=rows.device)
        self._forward(rows)

    def step(self, ctrl, nstep):
        """As the base class; ``ctrl`` a tensor on the device (or a host array, uploaded)."""
        self._ctrl.copy_(torch.as_tensor(ctrl))

        def substeps():
            for _ in range(nstep):
                self.mjw.step(self.wmodel, self.wdata)

        self._run(("step", nstep), substeps)
        self._reset_bad_worlds()

    def _reset_bad_worlds(self) -> None:
        """Count and reset the worlds that met a bad state or overflowed (module docstring)."""
        limit = mujoco.mjMAXVAL
        bad = torch.zeros(self.nsim, dtype=torch.bool, device=self._qpos.device)
        for values in (self._qpos, self._qvel, self._qacc):
            bad |= ~(values.abs() <= limit).all(1)  # NaN compares False
        overflow = self.wp.to_torch(self.wdata.overflow)
        if overflow.any():
            if not self._overflow_warned:
                warnings.warn(f"warp backend: contacts or constraints overflowed MuJoCo Warp's "
                              f"arrays (nconmax={self.nconmax}, njmax={self.njmax} per world) in "
                              f"{int((overflow != 0).sum())} world(s); their episodes end with "
                              "no winner", RuntimeWarning, stacklevel=3)
                self._overflow_warned = True
            bad |= overflow != 0
            overflow.zero_()
        if not bad.any():
            return
        ids = torch.nonzero(bad).flatten()
        self._errors[ids] += 1
        self._qpos[ids] = torch.as_tensor(self.model.qpos0, dtype=torch.float32,
                                          device=ids.device)
        self._qvel[ids], self._warmstart[ids] = 0.0, 0.0
        self._forward(ids)

    def set_model_field(self, name, ids, index, values):
        # Only the field itself changes (no set_const), as when editing one MjModel per scene.
        if name not in self._model_fields:
            self._model_fields[name] = np.array(self.model_field(name))
            field = getattr(self.wmodel, name)
            per_world = self.wp.array(self._model_fields[name].astype(np.float32),
                                      dtype=field.dtype, device=self.device)
            setattr(self.wmodel, name, per_world)
            self._graphs.clear()  # they read the shared field
        host = self._model_fields[name]
        index = index if isinstance(index, tuple) else (index,)
        ids = np.asarray(ids, dtype=np.int64)
        host[(ids,) + index] = values
        device_rows = self.wp.to_torch(getattr(self.wmodel, name)).reshape(host.shape)
        device_rows[torch.as_tensor(ids, device=device_rows.device)] = torch.as_tensor(
            host[ids], dtype=torch.float32, device=device_rows.device)

    def model_field(self, name):
        if name in self._model_fields:
            return self._model_fields[name]
        values = getattr(self.model, name)
        return np.broadcast_to(values, (self.nsim, *values.shape))

    def bad_state_counts(self):
        """A tensor on the device."""
        return self._errors.clone()
