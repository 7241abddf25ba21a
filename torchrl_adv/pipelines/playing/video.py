"""MP4 videos of episodes (MuJoCo offscreen rendering through dm_control: EGL or OSMesa).

The victim is drawn blue and its opponent red, as in the paper's snapshots. Episodes play
through ``env.rollout``, filmed by its callback, not TorchRL's ``VideoRecorder``: its MP4 writer
(``CSVLogger``) needs torchcodec and FFmpeg's shared libraries (imageio-ffmpeg ships its own).
"""

from __future__ import annotations

import os
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_adv.envs import GAMES, game_name, roles
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.runs import RunError

VICTIM_RGBA = (0.2, 0.35, 0.85, 1.0)
OPPONENT_RGBA = (0.85, 0.2, 0.2, 1.0)


class RenderingUnavailable(RunError):
    """No OpenGL backend could render offscreen."""


def render(physics, height: int = 360, width: int = 640) -> np.ndarray:
    """One RGB frame from the arena's ``overview`` camera."""
    try:
        return physics.render(height, width, camera_id="overview")
    except Exception as error:  # dm_control raises several types when no GL context exists
        backend = os.environ.get("MUJOCO_GL", "auto")
        raise RenderingUnavailable(
            f"Offscreen rendering failed with MUJOCO_GL={backend} ({error}). Install EGL "
            "(Debian: apt install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, or OSMesa "
            "(apt install libosmesa6) and set MUJOCO_GL=osmesa, before starting Python."
        ) from error


def record_players(game: str, players: dict, out_dir: str | os.PathLike, *,
                   episodes: int = 3, victim_group: str | None = None, seed: int = 0,
                   frame_skip: int = 2, height: int = 360, width: int = 640,
                   max_steps: int | None = None, env_kwargs: dict | None = None) -> list[Path]:
    """Play ``episodes`` episodes of the resolved ``players`` (group →
    :class:`~.players.Contestant`) and write one MP4 each, the victim blue."""
    game = game_name(game)
    victim_group, opponent_group = roles(game, victim_group)
    victim, opponent = players[victim_group].name, players[opponent_group].name
    env = matches.make_match_env(game, players, num_envs=1, seed=seed, **(env_kwargs or {}))
    base = env.base_env
    physics = base.physics[0]
    groups = GAMES[game].groups
    for k, group in enumerate(groups):
        geoms = base.batch.layout.players[k].geoms
        physics.model.ptr.geom_rgba[geoms] = VICTIM_RGBA if group == victim_group \
            else OPPONENT_RGBA
    policy = matches.joint_policy(players)
    fps = round(1.0 / (base.game.control_timestep * frame_skip))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    torch.manual_seed(seed)
    steps = max_steps or base.game.episode_limit  # every episode ends by then

    frames, steps_done = [], [0]

    def film(env, td):  # called by the rollout after every step
        steps_done[0] += 1
        if steps_done[0] % frame_skip == 0:
            frames.append(render(physics, height, width))

    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        for episode in range(episodes):
            td = env.reset()
            frames[:], steps_done[0] = [render(physics, height, width)], 0
            last = env.rollout(steps, policy, tensordict=td, auto_reset=False,
                               break_when_any_done=True, callback=film)[..., -1]
            winner = int(last["next", "winner"].reshape(-1)[0])
            if not last["next", "done"].all():
                outcome = "unfinished"
            else:
                outcome = "tie" if winner < 0 else f"{groups[winner]}-wins"
            path = out_dir / f"{game}_{Path(str(opponent)).stem}_vs_{Path(str(victim)).stem}_" \
                             f"{episode}_{outcome}.mp4"
            imageio.mimsave(path, frames, fps=fps, macro_block_size=8)
            paths.append(path)
    env.close()
    return paths
