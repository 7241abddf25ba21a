"""The errors of a run refused before (or instead of) its work: ``run.py`` prints their
message alone (the traceback with ``HYDRA_FULL_ERROR=1``)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from torchrl_adv.modules.zoo import ZooDownloadError


class RunError(Exception):
    """A run refused before (or instead of) doing its work: bad input, a busy run folder, a
    folder holding another run. The message says what is wrong and what to do."""


class ResumableError(RunError):
    """A run stopped at a point it can go on from once the cause is mended: ``run.py`` ends its
    message with the command that resumes it."""


class UnreadableRunFile(RunError, ValueError):
    """A JSON file of a run folder is cut short or damaged."""


@contextlib.contextmanager
def usage_errors(what: str = "") -> Iterator[None]:
    """Turn the errors of a bad name or file (unknown game, group or player, missing or corrupt
    policy file, a zoo that cannot be downloaded) into a :class:`RunError` with the same
    message."""
    try:
        yield
    except RunError:
        raise
    except (ValueError, KeyError, FileNotFoundError, ZooDownloadError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else str(error)
        raise RunError(f"{what}{message}") from error
