"""Helpers that compile the gym-compete reference scenes of ``../shared`` for comparison tests."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco

SHARED = Path(__file__).resolve().parents[2] / "shared"
ASSETS = SHARED / "reference" / "gym-compete-assets"
AGENT_ZOO = SHARED / "agent-zoo"

SCENE_FILES = {
    "kick_and_defend": "world_body_football.humanoid_body.humanoid_body.xml",
    "you_shall_not_pass": "world_body.humanoid_body.humanoid_body.xml",
    "sumo_humans": "world_body_arena.humanoid_body.humanoid_body.xml",
    "sumo_ants": "world_body_arena.ant_body.ant_body.xml",
    "run_to_goal_humans": "world_body.humanoid_body.humanoid_body.xml",
    "run_to_goal_ants": "world_body.ant_body.ant_body.xml",
}


def reference_model(game: str) -> mujoco.MjModel:
    """The reference scene compiled by modern MuJoCo, with the two attributes it rejects fixed."""
    xml = (ASSETS / SCENE_FILES[game]).read_text()
    xml = re.sub(r"<quality[^>]*numarrows[^>]*/>", "", xml)
    xml = xml.replace('conaffinity="0xffffffff"', 'conaffinity="1"')
    return mujoco.MjModel.from_xml_string(xml)
