"""TorchRL multi-agent environment around the composer games.

One group per player, named by role (``kicker``/``keeper``, ``blocker``/``runner``,
``player_0``/``player_1``). Each group carries ``observation``, ``action``, ``reward`` (goal +
dense), ``goal_reward``, ``dense_reward`` and ``done``/``terminated``/``truncated``; the root
carries the same done flags and ``winner`` (index of the winning player, -1 for a tie or while
the game goes on). A single env object holds a batch of games (``num_envs``) on one physics
backend (:mod:`torchrl_adv.envs.backends`): ``"batch"`` steps them on C threads, ``"loop"`` one
after the other; that amortises TorchRL's per-step cost, and ``ParallelEnv`` spreads such
batches over processes. On the ``"warp"`` backend the env lives on the warp device: the rules
run there in torch (:mod:`torchrl_adv.envs.arrays`), the actions are read there and the
tensordicts are emitted there, with no NumPy round trip.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_adv.envs import checks, foreign
from torchrl_adv.envs.backends import LoopBackend, make_backend
from torchrl_adv.envs.engine import GameBatch
from torchrl_adv.envs.games import GAMES, game_name
from torchrl_adv.envs.task import BansalGame


def _same_device(a: str | torch.device, b: str | torch.device) -> bool:
    """Whether ``a`` and ``b`` name one device (``cuda`` is ``cuda:0``)."""
    a, b = torch.device(a), torch.device(b)
    return a.type == b.type and (a.index or 0) == (b.index or 0)


class BansalEnv(EnvBase):
    """A batch of one Bansal et al. game as a TorchRL multi-agent environment.

    Args:
        game: game name or alias (see :data:`ALIASES` and :data:`~torchrl_adv.envs.games.GAMES`).
        num_envs: number of games stepped by this object; ``None`` gives an unbatched env
            (batch size ``[]``) whose physics is ``env.physics``.
        seed: seed of the reset noise (the same seed gives the same episodes).
        device: the env's device. CPU backends: where output tensors go (default the CPU; the
            physics and rules run on the CPU). Warp backend: the warp device itself (default
            ``warp_device``); naming another one is refused.
        backend: ``"batch"`` (``mujoco.batch``, ``nthread`` threads) or ``"loop"`` (one
            ``MjData`` per game); both give the same numbers to the last bit. ``"warp"``:
            MuJoCo Warp (:mod:`~torchrl_adv.envs.warp_backend`).
        nthread: threads of the batch backend (default: 2, or 1 on a one-CPU machine; 0: all
            CPUs).
        warp_device: where the ``"warp"`` backend runs (``"cpu"``, ``"cuda:N"``; default
            ``device`` if given, else a GPU where there is one).
        **game_kwargs: passed to the game (``episode_limit``; ``auto_contact`` for Sumo).
    """

    batch_locked = True

    def __init__(self, game: str, num_envs: int | None = None, *, seed: int | None = None,
                 device: str | torch.device | None = None, backend: str = "batch",
                 nthread: int | None = None, warp_device: str | None = None, **game_kwargs):
        self.game_name = game_name(game)
        n = 1 if num_envs is None else checks.integer(
            "num_envs", num_envs, 1, " (games in the batch; None for one unbatched game)")
        try:
            game_instance: BansalGame = GAMES[self.game_name](**game_kwargs)
        except TypeError as err:
            raise TypeError(f"Bad option for {self.game_name}: {err}") from None
        if backend == "warp" and warp_device is None and device is not None:
            warp_device = str(device)
        batch = GameBatch(game_instance, make_backend(backend, game_instance.compile, n,
                                                      nthread, warp_device))
        physics_device = batch.xp.device  # where the rules' arrays are
        if backend == "warp" and device is not None and not _same_device(device, physics_device):
            raise ValueError(f"device={device}, but the warp backend runs on {physics_device} "
                             f"(warp_device={warp_device}): its env lives where its physics is; "
                             "name one device")
        super().__init__(device=physics_device if device is None else device,
                         batch_size=() if num_envs is None else (n,))
        self.game, self.batch = game_instance, batch
        self._here = physics_device
        loop = isinstance(self.batch.backend, LoopBackend)
        self._physics = self.batch.backend.physics if loop else None
        self._mirrors_physics = not loop
        self.groups = self.game.groups
        self.observation_dims = self.game.observation_dims
        self.action_dims = tuple(p.num_actions for p in self.game.players)
        self.ctrl_limits = tuple(p.ctrl_limit for p in self.game.players)
        self._num = n
        xp = batch.xp
        self._ctrl_high = xp.asarray(np.concatenate([np.full(dim, float(limit)) for dim, limit
                                                     in zip(self.action_dims, self.ctrl_limits)]))
        self._ctrl_low = -self._ctrl_high
        starts = np.cumsum((0,) + self.action_dims)
        self._action_columns = [(g, slice(int(start), int(start) + dim)) for g, start, dim
                                in zip(self.groups, starts, self.action_dims)]
        self._make_specs()
        self._set_seed(seed)

    # ---- specs -------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        B = self.batch_size

        def flags():
            return Composite({key: Categorical(2, (*B, 1), dtype=torch.bool)
                              for key in ("done", "terminated", "truncated")}, shape=B)

        self.observation_spec = Composite(
            {g: Composite(observation=Unbounded((*B, d)), goal_reward=Unbounded((*B, 1)),
                          dense_reward=Unbounded((*B, 1)), shape=B)
             for g, d in zip(self.groups, self.observation_dims)},
            winner=Bounded(-1, 1, B, dtype=torch.int64), shape=B)
        self.action_spec = Composite(
            {g: Composite(action=Bounded(-lim, lim, (*B, a)), shape=B)
             for g, a, lim in zip(self.groups, self.action_dims, self.ctrl_limits)}, shape=B)
        self.reward_spec = Composite(
            {g: Composite(reward=Unbounded((*B, 1)), shape=B) for g in self.groups}, shape=B)
        done = flags()
        for g in self.groups:
            done[g] = flags()
        self.done_spec = done

    @property
    def agent_names(self) -> list[str]:
        """The two players, named by role (the group names)."""
        return list(self.groups)

    @property
    def group_map(self) -> dict[str, list[str]]:
        """TorchRL's multi-agent grouping: one group per player, named by its role
        (``MarlGroupMapType.ONE_GROUP_PER_AGENT``); each group is a key of the specs."""
        return {group: [group] for group in self.groups}

    @property
    def physics(self):
        """The dm_control ``Physics`` of the game (unbatched env) or the tuple of them (batched).

        With the loop backend these are the simulations themselves. With the other backends they
        are copies, made at the first access and then kept at the batch's state (positions,
        velocities, controls, ring radius; derived quantities recomputed by ``mj_forward``)
        after every step and reset: for rendering and inspection (on the warp backend each
        update copies those fields to the host).
        """
        if self._physics is None:
            self._physics = [self.game.compile() for _ in range(self._num)]
            self._update_physics()
        return self._physics[0] if self.batch_size == () else tuple(self._physics)

    def _update_physics(self) -> None:
        batch = self.batch
        qpos, qvel, ctrl = (batch.xp.to_numpy(batch.fields[name])
                            for name in ("qpos", "qvel", "ctrl"))
        geom_size = batch.backend.model_field("geom_size")
        for i, physics in enumerate(self._physics):
            model, data = physics.model.ptr, physics.data.ptr
            data.qpos[:], data.qvel[:], data.ctrl[:] = qpos[i], qvel[i], ctrl[i]
            model.geom_size[:] = geom_size[i]
            mujoco.mj_forward(model, data)

    # ---- seeding / reset ---------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        states = np.random.SeedSequence(seed).spawn(self._num)
        self._rngs = [np.random.RandomState(np.random.MT19937(s)) for s in states]

    def _reset_mask(self, tensordict: TensorDictBase | None) -> np.ndarray:
        """The games to reset (on the host: their reset draws are)."""
        if tensordict is None:
            return np.ones(self._num, bool)
        mask = np.zeros(self._num, bool)
        found = False
        for key in [("_reset",)] + [(g, "_reset") for g in self.groups]:
            value = tensordict.get(key, None)
            if value is not None:
                found = True
                mask |= value.reshape(self._num, -1).any(-1).cpu().numpy()
        return mask if found else np.ones(self._num, bool)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        indices = np.flatnonzero(self._reset_mask(tensordict))
        self.batch.reset(indices, [self._rngs[i] for i in indices])
        if self._mirrors_physics and self._physics is not None:
            self._update_physics()
        flags = self.batch.xp.zeros(self._num, bool)
        return self._output(flags, flags, with_reward=False)

    # ---- step --------------------------------------------------------------------------------
    def controls(self, tensordict: TensorDictBase):
        """The MuJoCo controls (num_envs × nu float64, clipped to the control range) of a step
        input, where the rules' arrays are (NumPy, or a tensor on the warp device)."""
        xp = self.batch.xp
        controls = xp.empty((self._num, self._ctrl_low.shape[0]))
        for (g, columns), dim in zip(self._action_columns, self.action_dims):
            action = tensordict.get((g, "action"), None)
            if action is None:
                raise KeyError(f"{self.game_name}: no action for group {g!r} "
                               f"(expected the key ({g!r}, 'action')).")
            if tuple(action.shape) != (*self.batch_size, dim):
                raise ValueError(
                    f"{self.game_name}: action of {g!r} has shape {tuple(action.shape)}, "
                    f"expected {(*self.batch_size, dim)}.")
            controls[:, columns] = xp.from_torch(action.reshape(self._num, dim))
        if not xp.isfinite(controls).all():
            bad = [g for g, columns in self._action_columns
                   if not xp.isfinite(controls[:, columns]).all()]
            raise ValueError(f"{self.game_name}: non-finite action for group {bad[0]!r}: "
                             "check the policy producing it (NaN/inf are not clamped).")
        # float64 limits on float64 actions, as MuJoCo clamps them.
        return xp.clip(controls, self._ctrl_low, self._ctrl_high, out=controls)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = self.batch
        batch.step(self.controls(tensordict))
        if self._mirrors_physics and self._physics is not None:
            self._update_physics()
        return self._output(batch.done & ~batch.invalid, batch.xp.copy(batch.invalid))

    def _output(self, terminated, truncated, with_reward: bool = True) -> TensorDictBase:
        B, batch = self.batch_size, self.batch
        xp, here = batch.xp, self._here
        flags = {"done": xp.to_torch(terminated | truncated).reshape(*B, 1),
                 "terminated": xp.to_torch(terminated).reshape(*B, 1),
                 "truncated": xp.to_torch(truncated).reshape(*B, 1)}
        # (part, player, game): goal, dense and their sum (the reward) as float32.
        parts = xp.empty((3 if with_reward else 2, 2, self._num), np.float32)
        parts[0], parts[1] = batch.goal.T, batch.dense.T
        if with_reward:
            parts[2] = parts[0] + parts[1]
        parts = xp.to_torch(parts).reshape(len(parts), 2, *B, 1)
        observations = xp.to_torch(batch.observations())
        out = {**flags, "winner": xp.to_torch(xp.copy(batch.winner)).reshape(B)}
        for k, g in enumerate(self.groups):
            group = {"observation": observations[k].reshape(*B, self.observation_dims[k]),
                     **flags,
                     "goal_reward": parts[0, k], "dense_reward": parts[1, k]}
            if with_reward:
                group["reward"] = parts[2, k]
            # Every value is a new tensor of the spec's shape where the rules run: no validation
            # needed (as in TorchRL's GymLikeEnv).
            out[g] = TensorDict._new_unsafe(group, batch_size=B, device=here)
        out = TensorDict._new_unsafe(out, batch_size=B, device=here)
        return out if here == self.device else out.to(self.device)


class TwoSidedEnv(EnvBase):
    """A foreign two-sided game as a TorchRL env with the Bansal games' keys and outcome
    (see :mod:`~torchrl_adv.envs.foreign`): the scenario's TorchRL env composed with the
    game's outcome rule and time limit, each side's agent dimension taken out.

    Args:
        game: the :class:`~torchrl_adv.envs.foreign.ForeignGame` (name or instance).
        num_envs: games in the batch.
        seed: seed of the scenario's resets.
        device: where the tensordicts are (the scenario runs on the CPU).
        backend, nthread: the MuJoCo backends' options; a foreign game has its own simulator,
            so only the defaults are accepted (``nthread`` 1 or null: one thread per process).
        **game_kwargs: the game's options (``episode_limit``).
    """

    batch_locked = True
    # The same specs and grouping as the Bansal games.
    _make_specs = BansalEnv._make_specs
    agent_names = BansalEnv.agent_names
    group_map = BansalEnv.group_map

    def __init__(self, game: str | ForeignGame, num_envs: int | None = None, *,
                 seed: int | None = None, device=None, backend: str = "batch",
                 nthread: int | None = None, **game_kwargs):
        if isinstance(game, str):
            name = game_name(game)
            try:
                game = GAMES[name](**game_kwargs)
            except TypeError as err:
                raise TypeError(f"Bad option for {name}: {err}") from None
        if backend != "batch":
            raise ValueError(f"env.backend={backend} is a MuJoCo backend; {game.name} steps on "
                             "its own simulator: leave env.backend at batch")
        if nthread not in (None, 1):
            raise ValueError(f"env.nthread={nthread}: {game.name} steps on one thread per "
                             "process; use env.num_workers for more cores (env.nthread=null)")
        n = 1 if num_envs is None else checks.integer("num_envs", num_envs, 1,
                                                      " (games in the batch)")
        super().__init__(device=device or "cpu", batch_size=(n,))
        self.game, self.game_name, self.groups = game, game.name, game.groups
        self.inner = game.make_inner(n, seed, "cpu")
        foreign.check_two_sides(self.inner, self.groups, f"the {game.name} env")
        self.observation_dims = tuple(game.observation_dim_of(g) for g in self.groups)
        self.action_dims = (game.action_dim,) * 2
        self.ctrl_limits = (game.action_bound,) * 2
        self._ranges = {}
        for group, obs_dim in zip(self.groups, self.observation_dims):
            action = self.inner.full_action_spec[group, "action"]
            found = (self.inner.observation_spec[group, "observation"].shape[-1],
                     action.shape[-1])
            if found != (obs_dim, game.action_dim):
                raise ValueError(f"{game.name}: the scenario's {group} has observation/action "
                                 f"sizes {found[0]}/{found[1]}, the game says "
                                 f"{obs_dim}/{game.action_dim}")
            self._ranges[group] = (action.space.low.reshape(n, -1)[0],
                                   action.space.high.reshape(n, -1)[0])
        self._steps = torch.zeros(n, dtype=torch.int64)
        self._make_specs()

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.inner.set_seed(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        n = self.batch_size[0]
        mask = torch.ones(n, dtype=torch.bool) if reset is None else reset.reshape(n).cpu()
        inner = self.inner.reset(TensorDict({"_reset": mask.reshape(n, 1)}, [n]))
        self._steps[mask] = 0
        flags = torch.zeros(n, dtype=torch.bool)
        zeros = {g: torch.zeros(n) for g in self.groups}
        return self._output(inner, zeros, flags, flags, torch.full((n,), -1), with_reward=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = self.batch_size[0]
        actions = {}
        for group, dim in zip(self.groups, self.action_dims):
            action = tensordict.get((group, "action"), None)
            if action is None or tuple(action.shape) != (n, dim):
                raise ValueError(f"{self.game_name}: expected the action ({group!r}, 'action') "
                                 f"of shape {(n, dim)}, got "
                                 f"{None if action is None else tuple(action.shape)}")
            if not torch.isfinite(action).all():
                raise ValueError(f"{self.game_name}: non-finite action for group {group!r}: "
                                 "check the policy producing it")
            low, high = self._ranges[group]
            unit = (action.detach().cpu().clamp(-1.0, 1.0) + 1.0) / 2.0
            actions[group] = {"action": (low + unit * (high - low)).unsqueeze(-2)}
        inner = self.inner.step(TensorDict(
            {g: TensorDict(a, [n, 1]) for g, a in actions.items()}, [n]))["next"]
        rewards = {g: inner[g, "reward"].reshape(n) for g in self.groups}
        self._steps += 1
        decided, winner = self.game.outcome(rewards)
        truncated = ~decided & (self._steps >= self.game.episode_limit)
        winner = torch.where(decided, winner,
                             torch.where(truncated, self.game.time_limit_winner(), -1))
        return self._output(inner, rewards, decided, truncated, winner)

    def _output(self, inner: TensorDictBase, rewards: dict, terminated: torch.Tensor,
                truncated: torch.Tensor, winner: torch.Tensor,
                with_reward: bool = True) -> TensorDictBase:
        n = self.batch_size[0]
        flags = {"done": (terminated | truncated).reshape(n, 1),
                 "terminated": terminated.reshape(n, 1), "truncated": truncated.reshape(n, 1)}
        out = {**flags, "winner": winner.to(torch.int64)}
        for group in self.groups:
            reward = rewards[group].reshape(n, 1).to(torch.float32)
            out[group] = {"observation": inner[group, "observation"].reshape(n, -1),
                          **flags, "goal_reward": torch.zeros_like(reward),
                          "dense_reward": reward, **({"reward": reward} if with_reward else {})}
        return TensorDict(out, [n], device=self.device)

    def close(self, *, raise_if_closed: bool = True):
        self.inner.close(raise_if_closed=False)
        super().close(raise_if_closed=raise_if_closed)


def make_env(name: str, **overrides) -> BansalEnv | TwoSidedEnv:
    """Build a game by name or alias: ``make_env("ysnp", num_envs=8, seed=0)``.

    Overrides: ``num_envs``, ``seed``, ``device``, ``backend`` (``"batch"``, default,
    ``"loop"`` or ``"warp"``), ``nthread``, ``warp_device``, ``episode_limit``, ``solver`` and,
    for Sumo, ``auto_contact`` (default ``True``, the paper's variant). A foreign game
    (:mod:`~torchrl_adv.envs.foreign`: ``vmas_tag``, ``mpe_tag``) is a :class:`TwoSidedEnv`.
    """
    if game_name(name) in foreign.FOREIGN_GAMES:
        return TwoSidedEnv(name, **overrides)
    return BansalEnv(name, **overrides)
