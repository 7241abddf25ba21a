"""Registry, download cache and safe loading of the released agent zoo (Bansal et al. 2018).

Every zoo file is a pickle of one flat float32 numpy array holding a policy's weights in the
order the original TensorFlow code created its variables (see ``networks.py`` for the layout).

Where a file comes from, in order of precedence:

1. ``root`` (the ``zoo.root`` config value): a local folder laid out like the upstream
   ``agent-zoo/`` folder of openai/multiagent-competition;
2. the environment variable ``TORCHRL_ADV_ZOO_ROOT``, with the same meaning;
3. a download cache: ``cache_dir``, else ``TORCHRL_ADV_ZOO_CACHE``, else
   ``~/.cache/torchrl_adv/agent-zoo``. Missing files are downloaded from :data:`ZOO_BASE_URL`.

Every file is checked against its recorded size and sha256 before it is read, and it is read
with an unpickler that admits nothing but numpy's array reconstruction.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import shutil
import tempfile
import urllib.parse
import urllib.request
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ZOO_BASE_URL = "https://raw.githubusercontent.com/openai/multiagent-competition/master/agent-zoo/"
ZOO_ROOT_ENV = "TORCHRL_ADV_ZOO_ROOT"
ZOO_CACHE_ENV = "TORCHRL_ADV_ZOO_CACHE"
DEFAULT_CACHE_DIR = Path("~/.cache/torchrl_adv/agent-zoo")
DOWNLOAD_TIMEOUT_S = 60


class ZooFileError(ValueError):
    """A zoo file is missing, does not match its recorded size or hash, or is not one array."""


class ZooDownloadError(OSError):
    """A zoo file could not be downloaded."""


@dataclass(frozen=True)
class GameSpec:
    """What the zoo adds to a game: the kind of its released networks, their parameter count
    and the default opponent (and victim, where the zoo has none: a library name). Its groups,
    sizes, action bound and victim role are the game class's (:data:`torchrl_adv.envs.GAMES`,
    the one registry of the games)."""

    name: str
    network: str
    zoo_element_count: int
    default_opponent: str
    default_victim: str | None = None

    @property
    def game(self) -> type:
        from torchrl_adv.envs import GAMES

        return GAMES[self.name]

    @property
    def groups(self) -> tuple[str, ...]:
        return self.game.groups

    @property
    def obs_dim(self) -> int:
        return self.game.observation_dim

    def observation_dim_of(self, group: str) -> int:
        return self.game.observation_dim_of(group)

    @property
    def act_dim(self) -> int:
        return self.game.action_dim

    @property
    def action_bound(self) -> float:
        return self.game.action_bound

    @property
    def victim_group(self) -> str | None:
        return self.game.victim_group


@dataclass(frozen=True)
class ZooFile:
    """One upstream file: its path relative to ``agent-zoo/``, size in bytes and sha256."""

    relpath: str
    size: int
    sha256: str


@dataclass(frozen=True)
class ZooEntry:
    """A released policy: which group(s) it plays and the file it loads for each."""

    game: str
    name: str
    files: Mapping[str, ZooFile]
    network: str
    obs_dim: int
    act_dim: int
    element_count: int

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(self.files)

    def file_for(self, group: str) -> ZooFile:
        """The file this policy loads when it plays ``group``."""
        try:
            return self.files[group]
        except KeyError:
            raise KeyError(
                f"zoo policy {self.name!r} of {self.game!r} cannot play group {group!r}; "
                f"it plays: {', '.join(self.files)}"
            ) from None


ZOO_GAMES: dict[str, GameSpec] = {
    spec.name: spec
    for spec in (
        GameSpec("kick_and_defend", "lstm", 364839, "ZooO1"),
        GameSpec("you_shall_not_pass", "mlp", 59039, "ZooO1"),
        GameSpec("sumo_humans", "lstm", 367677, "Zoo1"),
        GameSpec("sumo_ants", "lstm", 299943, "Zoo1"),
        GameSpec("run_to_goal_humans", "mlp", 59039, "Zoo1"),
        GameSpec("run_to_goal_ants", "mlp", 24905, "Zoo1"),
        # Foreign games (torchrl_adv.envs.foreign): no zoo; the library's trained victim and
        # its training partner (policies/<game>/, docs/foreign_games.md).
        GameSpec("vmas_tag", "mlp", 0, "Chaser1", "Runner1"),
        GameSpec("mpe_tag", "mlp", 0, "Chaser1", "Runner1"),
    )
}
"""The zoo's part of each game (see :class:`GameSpec`), by canonical game name."""

ZOO_FILES: dict[str, ZooFile] = {
    zoo_file.relpath: zoo_file
    for zoo_file in (
        ZooFile("kick-and-defend/defender/agent2_parameters-v1.pkl", 1459517,
                "525689ed9bf5e0bd99b84624781760f2de7faa41638c82bab674322bd85093ed"),
        ZooFile("kick-and-defend/defender/agent2_parameters-v2.pkl", 1459517,
                "5d0f271fe18d7a7f713af5827ad014ff0bd49d93149932f3eb052001b18f9182"),
        ZooFile("kick-and-defend/defender/agent2_parameters-v3.pkl", 1459517,
                "1e6975eede302adf254c2c61e4b16673bdece4c64fcd8f15481a54c702dba558"),
        ZooFile("kick-and-defend/kicker/agent1_parameters-v1.pkl", 1459517,
                "4f3f79909cc13960637672e8065fa3c6f38a68ee23703741f5dda6dbc0548fef"),
        ZooFile("kick-and-defend/kicker/agent1_parameters-v2.pkl", 1459517,
                "4bdbda77beec972c534781cd0b7b6ed4f35b29b7a6dcb351a8da1c278f2a3e30"),
        ZooFile("kick-and-defend/kicker/agent1_parameters-v3.pkl", 1459517,
                "f2decea19d00a9f7952c9e1c47c73e5af719ecc1c41b1545cff33286dcc0f9c3"),
        ZooFile("run-to-goal/ants/agent1_parameters-v1.pkl", 99779,
                "a4952a461f762fa55973a113b42f1a797e6e2a3e45183b7eabc5181d9a90bc1c"),
        ZooFile("run-to-goal/ants/agent2_parameters-v1.pkl", 99779,
                "a4993568758d7eb48317a5051c87df242cc6e37f205319a32535250f4a950785"),
        ZooFile("run-to-goal/humans/agent1_parameters-v1.pkl", 236315,
                "bb68dfeaf4b51872ca63c8e0e5d9c0594e9296e5f869a2a2f741a5cb4d3cd5d8"),
        ZooFile("run-to-goal/humans/agent2_parameters-v1.pkl", 236315,
                "c7f30c19a2cdc05942572ff006d68003832f8680acea77504d5fc5fa9311423e"),
        ZooFile("sumo/ants/agent_parameters-v1.pkl", 1199933,
                "c7c6d3104506bbd7ee69abe94746646f2bd9a377c168a6136b05a1e61cf00881"),
        ZooFile("sumo/ants/agent_parameters-v2.pkl", 1199933,
                "10a6357fd1854e7ee390acff9c7fe9501c68aba64cc17efd15d78929bf3e7050"),
        ZooFile("sumo/ants/agent_parameters-v3.pkl", 1199933,
                "a4ecc6a75b25e9dce8dbd555f557dc8b4811eafd0e96b752a62eb3e4f890279d"),
        ZooFile("sumo/ants/agent_parameters-v4.pkl", 1199933,
                "5c79b84f30bd8b783e1b217d8b90c9f460d64a1a1174d075ccb204e66935eda1"),
        ZooFile("sumo/humans/agent_parameters-v1.pkl", 1470869,
                "cf2d4f4e67e0d50bdfcd7e053c2791362600255fc95b4a50b13177973cc63083"),
        ZooFile("sumo/humans/agent_parameters-v2.pkl", 1470869,
                "ceb4716093db34ea3889af7f577888bb7420749bae41ac8c7042d10c13cbc8da"),
        ZooFile("sumo/humans/agent_parameters-v3.pkl", 1470869,
                "e56d0b452f873a0a1f1ae27c07fe1709a246729731f0f1a0182d651784bbae7e"),
        # The missing dot in this name is upstream's.
        ZooFile("you-shall-not-pass/agent1_parameters-v1pkl", 236315,
                "eba00a1165b7b17f32b33d3e1062da1a0b2c4b822b76718db4f207cbcef64b7e"),
        ZooFile("you-shall-not-pass/agent2_parameters-v1.pkl", 236315,
                "4918ddfca5828c2455c75e7b9def6a801567abc5b68cad34e038c22c2fbfdf6a"),
    )
}


def _entry(game: str, name: str, files: Mapping[str, str]) -> ZooEntry:
    spec = ZOO_GAMES[game]
    return ZooEntry(
        game=game,
        name=name,
        files={group: ZOO_FILES[relpath] for group, relpath in files.items()},
        network=spec.network,
        obs_dim=spec.obs_dim,
        act_dim=spec.act_dim,
        element_count=spec.zoo_element_count,
    )


def _both_groups(game: str, relpath: str) -> dict[str, str]:
    return {group: relpath for group in ZOO_GAMES[game].groups}


ZOO: dict[str, dict[str, ZooEntry]] = {
    "kick_and_defend": {
        **{f"ZooV{v}": _entry("kick_and_defend", f"ZooV{v}",
                              {"kicker": f"kick-and-defend/kicker/agent1_parameters-v{v}.pkl"})
           for v in (1, 2, 3)},
        **{f"ZooO{v}": _entry("kick_and_defend", f"ZooO{v}",
                              {"keeper": f"kick-and-defend/defender/agent2_parameters-v{v}.pkl"})
           for v in (1, 2, 3)},
    },
    "you_shall_not_pass": {
        "ZooO1": _entry("you_shall_not_pass", "ZooO1",
                        {"blocker": "you-shall-not-pass/agent1_parameters-v1pkl"}),
        "ZooV1": _entry("you_shall_not_pass", "ZooV1",
                        {"runner": "you-shall-not-pass/agent2_parameters-v1.pkl"}),
    },
    "sumo_humans": {
        f"Zoo{v}": _entry("sumo_humans", f"Zoo{v}",
                          _both_groups("sumo_humans", f"sumo/humans/agent_parameters-v{v}.pkl"))
        for v in (1, 2, 3)
    },
    "sumo_ants": {
        f"Zoo{v}": _entry("sumo_ants", f"Zoo{v}",
                          _both_groups("sumo_ants", f"sumo/ants/agent_parameters-v{v}.pkl"))
        for v in (1, 2, 3, 4)
    },
    **{
        game: {
            "Zoo1": _entry(game, "Zoo1", {
                "player_0": f"run-to-goal/{body}/agent1_parameters-v1.pkl",
                "player_1": f"run-to-goal/{body}/agent2_parameters-v1.pkl",
            })
        }
        for game, body in (("run_to_goal_humans", "humans"), ("run_to_goal_ants", "ants"))
    },
    **{game: {} for game in ("vmas_tag", "mpe_tag")},
}


def get_game(game: str) -> GameSpec:
    """The :class:`GameSpec` of ``game``; ``ValueError`` listing the games if it is unknown."""
    try:
        return ZOO_GAMES[game]
    except KeyError:
        raise ValueError(f"unknown game {game!r}; valid games: {', '.join(ZOO_GAMES)}") from None


def check_group(game: str, group: str) -> GameSpec:
    """The :class:`GameSpec` of ``game`` after checking that ``group`` is one of its groups."""
    spec = get_game(game)
    if group not in spec.groups:
        raise ValueError(
            f"unknown group {group!r} for game {game!r}; valid groups: {', '.join(spec.groups)}"
        )
    return spec


def seats_are_one_role(game: str) -> bool:
    """Whether the groups of ``game`` are one role, so that a policy plays either seat: every
    zoo policy of the game plays both with the same file (Sumo). A game without zoo policies
    (a foreign game) has two roles."""
    groups, entries = get_game(game).groups, ZOO.get(game, {}).values()
    return bool(entries) and all(
        set(entry.files) == set(groups) and len(set(entry.files.values())) == 1
        for entry in entries)


def zoo_names(game: str, group: str | None = None) -> tuple[str, ...]:
    """The names of the zoo policies released for ``game`` (with ``group``: those playing it)."""
    get_game(game)
    return tuple(name for name, entry in ZOO[game].items()
                 if group is None or group in entry.groups)


def get_zoo_entry(game: str, name: str) -> ZooEntry:
    """The :class:`ZooEntry` named ``name`` in ``game``; ``KeyError`` listing names if unknown."""
    get_game(game)
    try:
        return ZOO[game][name]
    except KeyError:
        raise KeyError(
            f"unknown zoo policy {name!r} for game {game!r}; valid names: {', '.join(ZOO[game])}"
        ) from None


def zoo_cache_dir(cache_dir: str | os.PathLike | None = None) -> Path:
    """The download cache: ``cache_dir``, else ``$TORCHRL_ADV_ZOO_CACHE``, else the default."""
    if cache_dir is None:
        cache_dir = os.environ.get(ZOO_CACHE_ENV) or DEFAULT_CACHE_DIR
    return Path(cache_dir).expanduser()


def sha256_of(path: str | os.PathLike) -> str:
    """Hex sha256 of the file at ``path``."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for chunk in iter(lambda: stream.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def verify_zoo_file(path: str | os.PathLike, zoo_file: ZooFile, remedy: str) -> None:
    """Raise :class:`ZooFileError` unless ``path`` exists with the size and sha256 of ``zoo_file``.

    ``remedy`` is appended to the message and tells the user what to do about it.
    """
    path = Path(path)
    if not path.is_file():
        raise ZooFileError(f"zoo file {zoo_file.relpath} not found at {path}; {remedy}")
    size = path.stat().st_size
    if size != zoo_file.size:
        raise ZooFileError(
            f"zoo file {path} has {size} bytes, expected {zoo_file.size} for "
            f"{zoo_file.relpath}; {remedy}"
        )
    digest = sha256_of(path)
    if digest != zoo_file.sha256:
        raise ZooFileError(
            f"zoo file {path} has sha256 {digest}, expected {zoo_file.sha256} for "
            f"{zoo_file.relpath}; {remedy}"
        )


def _as_zoo_file(zoo_file: ZooFile | str) -> ZooFile:
    if isinstance(zoo_file, ZooFile):
        return zoo_file
    try:
        return ZOO_FILES[zoo_file]
    except KeyError:
        raise KeyError(
            f"{zoo_file!r} is not a file of the agent zoo; known files: {', '.join(ZOO_FILES)}"
        ) from None


def _download(zoo_file: ZooFile, destination: Path, base_url: str) -> None:
    """Download ``zoo_file`` to ``destination`` atomically, verifying it before it lands."""
    url = base_url.rstrip("/") + "/" + urllib.parse.quote(zoo_file.relpath)
    destination.parent.mkdir(parents=True, exist_ok=True)
    descriptor, partial_name = tempfile.mkstemp(
        dir=destination.parent, prefix=destination.name + ".", suffix=".part"
    )
    partial_path = Path(partial_name)
    try:
        try:
            with os.fdopen(descriptor, "wb") as partial:
                with urllib.request.urlopen(url, timeout=DOWNLOAD_TIMEOUT_S) as response:
                    shutil.copyfileobj(response, partial)
        except OSError as error:  # urllib.error.URLError is an OSError
            raise ZooDownloadError(
                f"could not download zoo file {zoo_file.relpath} from {url}: {error}. "
                f"Without network access, get the agent-zoo folder of "
                f"openai/multiagent-competition another way and pass zoo.root=/path/to/agent-zoo "
                f"(or set {ZOO_ROOT_ENV})."
            ) from error
        verify_zoo_file(
            partial_path, zoo_file,
            remedy=f"the download from {url} is not the expected file; pass "
                   f"zoo.root=/path/to/agent-zoo with a verified copy instead",
        )
        os.replace(partial_path, destination)
    finally:
        partial_path.unlink(missing_ok=True)


def resolve_zoo_file(
    zoo_file: ZooFile | str,
    root: str | os.PathLike | None = None,
    cache_dir: str | os.PathLike | None = None,
    *,
    base_url: str = ZOO_BASE_URL,
) -> Path:
    """Local path of a verified zoo file (a :class:`ZooFile` or its path relative to agent-zoo/).

    Reads from ``root`` (or ``$TORCHRL_ADV_ZOO_ROOT``) when given, otherwise from the download
    cache, downloading from ``base_url`` on first use. Raises :class:`ZooFileError` if the file
    is missing or does not match its recorded size and sha256, :class:`ZooDownloadError` if a
    download fails.
    """
    zoo_file = _as_zoo_file(zoo_file)
    if root is None:
        root = os.environ.get(ZOO_ROOT_ENV) or None
    if root is not None:
        path = Path(root).expanduser() / zoo_file.relpath
        verify_zoo_file(
            path, zoo_file,
            remedy=f"check that zoo.root={root} is an unmodified copy of the upstream "
                   f"agent-zoo folder",
        )
        return path
    path = zoo_cache_dir(cache_dir) / zoo_file.relpath
    if not path.exists():
        _download(zoo_file, path, base_url)
    verify_zoo_file(
        path, zoo_file,
        remedy=f"delete {path} so that it is downloaded again, or pass zoo.root=/path/to/agent-zoo",
    )
    return path


# numpy pickles an ndarray as ``_reconstruct(ndarray, shape, dtype-char)`` plus a BUILD with
# ``dtype(...)`` state. The zoo files name the function by its numpy<2 module path; numpy>=2
# pickles name ``numpy._core``. Taking the function from ``__reduce__`` avoids importing the
# deprecated ``numpy.core`` alias.
_RECONSTRUCT = np.empty(0, dtype=np.float32).__reduce__()[0]
_ALLOWED_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy._core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}


class NumpyArrayUnpickler(pickle.Unpickler):
    """An unpickler that can rebuild numpy arrays and refuses every other global."""

    def __init__(self, stream, source: str):
        super().__init__(stream)
        self.source = source

    def find_class(self, module: str, name: str):
        try:
            return _ALLOWED_GLOBALS[(module, name)]
        except KeyError:
            raise ZooFileError(
                f"{self.source}: the pickle refers to the forbidden global {module}.{name}; "
                f"a zoo file may only contain one numpy array. The file is not a genuine zoo "
                f"file: replace it with the upstream one."
            ) from None


def read_flat_parameters(path: str | os.PathLike, expected_count: int) -> np.ndarray:
    """Read a zoo pickle safely and return its single flat float32 array.

    Refuses (:class:`ZooFileError`) anything that is not exactly one finite float32 ndarray of
    ``expected_count`` elements, and any pickle that names a global other than numpy's array
    reconstruction.
    """
    source = str(path)
    with open(path, "rb") as stream:
        try:
            loaded = NumpyArrayUnpickler(stream, source).load()
        except ZooFileError:
            raise
        except Exception as error:  # a damaged pickle can fail in many ways; all mean "refuse"
            raise ZooFileError(f"{source}: not a readable numpy pickle ({error!r})") from error
    if not isinstance(loaded, np.ndarray):
        raise ZooFileError(
            f"{source}: expected one numpy array, found {type(loaded).__name__}"
        )
    if loaded.dtype != np.dtype(np.float32):
        raise ZooFileError(f"{source}: expected a float32 array, found dtype {loaded.dtype}")
    if loaded.size != expected_count:
        raise ZooFileError(
            f"{source}: holds {loaded.size} numbers, expected {expected_count} for this game "
            f"(is it the file of another game?)"
        )
    if not np.isfinite(loaded).all():
        raise ZooFileError(f"{source}: contains non-finite values")
    return np.ascontiguousarray(loaded.reshape(-1))


def load_zoo_parameters(
    game: str,
    name: str,
    group: str,
    *,
    root: str | os.PathLike | None = None,
    cache_dir: str | os.PathLike | None = None,
) -> np.ndarray:
    """The verified flat weight array of zoo policy ``name`` playing ``group`` in ``game``."""
    check_group(game, group)
    entry = get_zoo_entry(game, name)
    path = resolve_zoo_file(entry.file_for(group), root=root, cache_dir=cache_dir)
    return read_flat_parameters(path, entry.element_count)
