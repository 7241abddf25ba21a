"""What the merge steps of multiruns share: a Hydra callback and a command line around a
``merge(*directories, out_dir=None)`` function, which raises ``FileNotFoundError`` or
``ValueError`` with the reason where the runs cannot be merged."""

from __future__ import annotations

import argparse
import atexit
import copy
import logging
import os
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf, open_dict

from torchrl_adv.pipelines.runs import MULTIRUN_RECORD

log = logging.getLogger(__name__)

BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"


def sweep_job_folders(config) -> list[Path] | None:
    """The job folders of the multirun ``config`` describes, as Hydra's basic sweeper names
    them (``hydra.sweep.dir``/``hydra.sweep.subdir`` of every job); None for another sweeper."""
    from hydra._internal.config_loader_impl import get_overrides_dirname
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    if OmegaConf.select(config, "hydra.sweeper._target_") != BASIC_SWEEPER:
        return None
    parser = OverridesParser.create()
    params = [f"{key}={value}" for key, value in (config.hydra.sweeper.params or {}).items()]
    jobs = BasicSweeper.split_arguments(
        parser.parse_overrides([*params, *config.hydra.overrides.task]), None)[0]
    naming = config.hydra.job.config.override_dirname
    folders = []
    for number, job in enumerate(jobs):
        hydra = copy.deepcopy(config.hydra)
        with open_dict(hydra):
            hydra.job.num = number
            hydra.job.override_dirname = get_overrides_dirname(
                parser.parse_overrides(job), list(naming.exclude_keys), naming.item_sep,
                naming.kv_sep)
        subdir = OmegaConf.select(OmegaConf.create({"hydra": hydra}), "hydra.sweep.subdir")
        folders.append(Path(config.hydra.sweep.dir) / str(subdir))
    return folders


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file under ``folder`` but the multirun's record and the logs
    that every start appends to."""
    return {str(path): (path.stat().st_size, path.stat().st_mtime_ns)
            for path in folder.rglob("*")
            if path.is_file() and path.name != MULTIRUN_RECORD and path.suffix != ".log"}


class MergeOnMultirunEnd(Callback):
    """Hydra callback: call :attr:`merge` on the sweep folder once all jobs are done (with
    :attr:`this_sweep_only`, on the job folders of this sweep alone: those of earlier sweeps in
    the same folder are left out, and named). Runs that cannot be merged are reported, not
    raised: the jobs' own results are already saved.

    A multirun that ends before its end without any job changing a file (its jobs refused,
    say ``resume=true`` with another config) leaves the sweep folder as it was: Hydra's
    ``multirun.yaml``, rewritten when the sweep starts, is put back."""

    merge = None  # set by subclasses: staticmethod(merge function)
    this_sweep_only = False

    def on_multirun_start(self, config, **kwargs) -> None:
        sweep = Path(config.hydra.sweep.dir)
        record = sweep / MULTIRUN_RECORD
        if not record.is_file():
            return
        before = record.read_bytes(), record.stat(), _files(sweep)
        self._ended = False

        def restore_if_nothing_ran() -> None:
            if self._ended or _files(sweep) != before[2]:
                return
            record.write_bytes(before[0])
            os.utime(record, ns=(before[1].st_atime_ns, before[1].st_mtime_ns))

        atexit.register(restore_if_nothing_ran)

    def on_multirun_end(self, config, **kwargs) -> None:
        self._ended = True
        sweep = Path(config.hydra.sweep.dir)
        folders = sweep_job_folders(config) if self.this_sweep_only else None
        try:
            if folders is None:
                self.merge(sweep)
                return
            ran = [folder for folder in folders if folder.is_dir()]
            left_out = sorted(child for child in sweep.iterdir()
                              if child.is_dir() and child not in ran)
            if left_out:
                log.warning("left out of the merge, as not of this sweep: %s",
                            ", ".join(map(str, left_out)))
            self.merge(*ran, out_dir=sweep)
        except (FileNotFoundError, ValueError) as error:
            log.error("the runs of %s were not merged: %s", config.hydra.sweep.dir, error)


def command_line(merge, description: str, options: dict[str, dict] | None = None) -> None:
    """``python -m <module> DIR [DIR ...] [--out DIR] [--<option> ...]``: each of ``options``
    (flag: ``add_argument`` keywords) is passed to ``merge`` as the keyword of its name."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("directories", nargs="+")
    parser.add_argument("--out", default=None)
    for flag, keywords in (options or {}).items():
        parser.add_argument(flag, **keywords)
    args = vars(parser.parse_args())
    directories, out = args.pop("directories"), args.pop("out")
    try:
        print(merge(*directories, out_dir=out, **args))
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
