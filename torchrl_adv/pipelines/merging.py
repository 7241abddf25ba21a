"""What the merge steps of multiruns share: a Hydra callback and a command line around a
``merge(*directories, out_dir=None)`` function, which raises ``FileNotFoundError`` or
``ValueError`` with the reason where the runs cannot be merged."""

from __future__ import annotations

import argparse
import logging

from hydra.experimental.callback import Callback

log = logging.getLogger(__name__)


class MergeOnMultirunEnd(Callback):
    """Hydra callback: call :attr:`merge` on the sweep folder once all jobs are done. Runs that
    cannot be merged are reported, not raised: the jobs' own results are already saved."""

    merge = None  # set by subclasses: staticmethod(merge function)

    def on_multirun_end(self, config, **kwargs) -> None:
        try:
            self.merge(config.hydra.sweep.dir)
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
