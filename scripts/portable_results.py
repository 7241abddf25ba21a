"""Spell the paths in committed run files relative to the project, as the pipelines now write
them (``torchrl_adv.pipelines.runs.portable``), so that the files hold no path of the machine
that made them:

    python scripts/portable_results.py --checkout /work/main --checkout /work/wt-run \\
        results policies

Every text file under the folders (run records, Hydra configs, logs, tables) is rewritten in
place: the paths in each ``--checkout`` (a checkout of the project that made some of the runs)
spelled as the project's own, then those above the first checkout relative to it
(``../shared/agent-zoo``). Prints the files changed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from torchrl_adv.pipelines.runs import portable

TEXT = (".json", ".yaml", ".log", ".csv", ".md", ".txt")


def rewrite(text: str, checkouts: list[Path]) -> str:
    """``text`` with the checkouts' paths spelled from the project root (see the docstring)."""
    for checkout in checkouts:
        text = portable(text, checkout, above=False)
    return portable(text, checkouts[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path)
    parser.add_argument("--checkout", action="append", type=Path, required=True)
    args = parser.parse_args()
    for folder in args.folders:
        for path in sorted(folder.rglob("*")):
            if path.suffix in TEXT and path.is_file():
                text = path.read_text(encoding="utf-8")
                if rewrite(text, args.checkout) != text:
                    path.write_text(rewrite(text, args.checkout), encoding="utf-8")
                    print(path)


if __name__ == "__main__":
    main()
