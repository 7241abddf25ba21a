"""The files that record a run, how they are written and read: JSON records written
atomically, every path in them, in ``.hydra/`` and in ``run.log`` spelled relative to the
project (:func:`portable`), so that a run folder travels."""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Mapping
from pathlib import Path

from torchrl_adv.modules import atomic_write
from torchrl_adv.pipelines.runs.errors import UnreadableRunFile


def read_run_json(path: str | os.PathLike) -> dict:
    """The JSON of a run file (``score.json``, ``result.json``, ``density.json``, ...), or an
    :class:`UnreadableRunFile` naming it and the ways out."""
    try:
        return json.loads(Path(path).read_text())
    except (ValueError, UnicodeDecodeError) as error:  # JSONDecodeError is a ValueError
        raise UnreadableRunFile(
            f"{path} is cut short or damaged ({error}). Delete it and run again with "
            "resume=true to redo what it records, or start the run over with overwrite=true"
        ) from None


# ---- paths in run files -----------------------------------------------------------------------
RESULT, SCORE, DENSITY = "result.json", "score.json", "density.json"
"""The files that record a finished run: a training run's, a score's, an activation analysis'."""
MULTIRUN_RECORD = "multirun.yaml"
"""Hydra's record of a multirun, in the sweep folder."""


def _anchors(root: Path, above: bool) -> list[tuple[re.Pattern, str]]:
    """(pattern of an absolute folder, its spelling from ``root``): ``root``, then (``above``)
    each folder above it but the file system's root."""
    folders = [root, *root.parents] if above else [root]
    return [(re.compile(r"(?<![\w.~/-])" + re.escape(str(folder)) + r"(/|(?![\w.~-]))"),
             "/".join([".."] * depth) or ".")
            for depth, folder in enumerate(folders) if folder != folder.parent]


def portable(text: str, root: str | os.PathLike | None = None, above: bool = True) -> str:
    """``text`` (a path, an override, a config, a log line) with every absolute path in the
    project root, or (``above``) in a folder above it other than ``/``, spelled relative to the
    root: ``results/runs/x``, ``../shared/agent-zoo``. The root is the working directory
    (``run.py`` starts there, Hydra keeps it and relative paths are read from it); paths
    elsewhere (``/tmp/...``) are left as they are. Run files hold paths spelled so, and a
    project moved or copied to another machine reads them as they were meant."""
    root = Path(root if root is not None else Path.cwd()).absolute()
    for pattern, relative in _anchors(root, above):
        text = pattern.sub(lambda match, relative=relative: (
            relative if not match.group(1) else "" if relative == "." else relative + "/"),
            text)
    return text


def portable_record(data):
    """``data`` (JSON-like: dicts, lists, strings, numbers) with every string :func:`portable`."""
    if isinstance(data, str):
        return portable(data)
    if isinstance(data, Mapping):
        return {key: portable_record(value) for key, value in data.items()}
    if isinstance(data, (list, tuple)):
        return [portable_record(value) for value in data]
    return data


def write_record(path: str | os.PathLike, record: Mapping) -> None:
    """Write a run's JSON record (``result.json``, ``score.json``, ...) atomically, its paths
    :func:`portable`."""
    with atomic_write(path, "w") as partial:
        json.dump(portable_record(record), partial, indent=2, default=str)


class PortableFormatter(logging.Formatter):
    """The formatter of ``run.log`` (``conf/config.yaml``): each line :func:`portable`."""

    def format(self, record: logging.LogRecord) -> str:
        return portable(super().format(record))
