"""What the merge steps of multiruns share: a Hydra callback and a command line around a
``merge(*directories, out_dir=None)`` function."""

from __future__ import annotations

import argparse

from hydra.experimental.callback import Callback


class MergeOnMultirunEnd(Callback):
    """Hydra callback: call :attr:`merge` on the sweep folder once all jobs are done."""

    merge = None  # set by subclasses: staticmethod(merge function)

    def on_multirun_end(self, config, **kwargs) -> None:
        self.merge(config.hydra.sweep.dir)


def command_line(merge, description: str) -> None:
    """``python -m <module> DIR [DIR ...] [--out DIR]``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("directories", nargs="+")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    print(merge(*args.directories, out_dir=args.out))
