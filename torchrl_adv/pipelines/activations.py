"""Activation analysis of a victim (paper section 5.3, appendix B): datasets, GMM, t-SNE.

    python run.py +experiment=activations env=ysnp opponents=[ZooO1,Rand,Zero,path/adversary.pt]

1. **Datasets.** The victim plays each opponent through TorchRL's collector (as scoring
   does); its hidden activations (``(group, "activations")``: MLP victims the two 64-wide tanh
   layers, LSTM victims the 128-wide fc output) are stored per timestep of whole episodes
   (``episode``: the collector's trajectory id) as a memory-mapped tensordict, one folder per
   opponent, with ``dataset.json``. The episodes recorded are those of the hand-written loop
   this replaced, bit for bit (the same seed gives the same dataset). In a notebook::

       from tensordict import TensorDict
       td = TensorDict.load_memmap("activations/ZooV1_vs_Rand")   # td["activations"]: [N, 128]

2. **Density.** A scikit-learn ``GaussianMixture`` is fitted on the activations against the
   normal opponent (train split, by episode), the number of components and the covariance type
   chosen by held-out log-likelihood (BIC reported too); every opponent's activations are then
   scored: ``density.json`` and ``density.png`` (mean log-likelihood with 95% intervals over
   episodes, like Figure 5a).
3. **t-SNE** (scikit-learn) of a subsample of every dataset, coloured by opponent
   (``tsne.png``) and one panel per opponent (``tsne_by_opponent.png``).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tqdm.auto import tqdm

from torchrl_adv.envs import game_name
from torchrl_adv.pipelines import runs, settings
from torchrl_adv.pipelines.playing import matches
from torchrl_adv.pipelines.playing.players import file_digest, player_label, resolve_player
from torchrl_adv.pipelines.reports.plotting import plt

log = logging.getLogger(__name__)

DATASET_RECORD = "dataset.json"
"""A dataset's record, written last: what it holds, and the size and sha256 of every file."""


def _file_record(file: Path) -> dict:
    return {"bytes": file.stat().st_size, "sha256": file_digest(file)}


def collect(game: str, victim: str, opponent: str, out_dir: str | os.PathLike, *,
            timesteps: int = 20_000, victim_group: str | None = None, zoo: dict | None = None,
            num_envs: int = 16, seed: int = 0, progress: bool = True,
            env_kwargs: dict | None = None) -> Path:
    """Play ``opponent`` against ``victim`` (player names, resolved here) and record the
    victim's activations: :func:`collect_players`."""
    from torchrl_adv.envs import roles

    game = game_name(game)
    victim_group, opponent_group = roles(game, victim_group)
    players = {victim_group: resolve_player(game, victim, victim_group, zoo=zoo,
                                            activations=True),
               opponent_group: resolve_player(game, opponent, opponent_group, zoo=zoo)}
    return collect_players(game, players, out_dir, timesteps=timesteps,
                           victim_group=victim_group, num_envs=num_envs, seed=seed,
                           progress=progress, env_kwargs=env_kwargs)


def collect_players(game: str, players: dict, out_dir: str | os.PathLike, *,
                    timesteps: int = 20_000, victim_group: str | None = None,
                    num_envs: int = 16, seed: int = 0, progress: bool = True,
                    env_kwargs: dict | None = None) -> Path:
    """Play the resolved ``players`` (group → :class:`~.players.Contestant`, the victim's with
    ``activations=True``) with TorchRL's collector until ``timesteps`` steps of whole episodes
    are recorded; save ``activations`` (and ``lstm_h`` for LSTM victims), ``episode`` (the
    collector's trajectory id) and ``step`` as a memory-mapped tensordict in
    ``out_dir/<victim>_vs_<opponent>`` (``env_kwargs``: the env options of
    :func:`~.matches.make_match_env`)."""
    from torchrl_adv.envs import roles

    game = game_name(game)
    victim_group, opponent_group = roles(game, victim_group)
    victim, opponent = players[victim_group].name, players[opponent_group].name
    env = matches.make_match_env(game, players, num_envs=num_envs, seed=seed,
                                 **(env_kwargs or {}))
    torch.manual_seed(seed)
    collector = matches.match_collector(env, matches.joint_policy(players))
    bar = tqdm(total=timesteps, desc=f"{opponent} activations", disable=not progress,
               leave=False)
    try:
        played = _play_until_recorded(collector, timesteps, victim_group, bar)
    finally:
        bar.close()
        collector.shutdown()
        env.close(raise_if_closed=False)
    dataset = _whole_episodes(played, victim_group)
    path = Path(out_dir) / f"{player_label(victim)}_vs_{player_label(opponent)}"
    dataset.memmap(path, existsok=True)
    record = {
        "game": game, "victim": victim, "opponent": opponent, "victim_group": victim_group,
        "timesteps": len(dataset), "episodes": int(dataset["episode"].unique().numel()),
        "seed": seed, "keys": {
            "activations": "victim policy branch hidden activations (MLP: two tanh layers "
                           "concatenated; LSTM: fc + ReLU output), [N, 128]",
            "lstm_h": "LSTM victims: the policy LSTM output, [N, 128]",
            "episode": "episode id", "step": "step within the episode"},
        "files": {str(file.relative_to(path)): _file_record(file)
                  for file in sorted(path.rglob("*"))
                  if file.is_file() and file.name != DATASET_RECORD}}
    runs.write_record(path / DATASET_RECORD, record)  # last: the dataset is whole
    return path



@torch.no_grad()
def _play_until_recorded(collector, timesteps: int, victim_group: str, bar) -> TensorDict:
    """The collector's steps (sub-envs × steps) up to the one at which the episodes ended so
    far add up to ``timesteps`` steps: the victim's activations, trajectory ids, step counts
    and dones."""
    keys = None
    batches, recorded = [], 0
    for data in collector:
        if keys is None:
            keys = [(victim_group, k) for k in ("activations", "lstm_h")
                    if (victim_group, k) in data.keys(True)]
        done = data["next", "done"].squeeze(-1)
        ended_steps = (data["next", "step_count"].squeeze(-1) * done).sum(0)  # per step
        total = recorded + ended_steps.cumsum(0)
        last = int(torch.searchsorted(total, timesteps)) + 1  # T + 1 while fewer
        batches.append(data.select(*keys, ("collector", "traj_ids"), "step_count",
                                   ("next", "done"))[:, :last])
        bar.update(int(total[:last][-1]) - recorded)
        recorded = int(total[:last][-1])
        if recorded >= timesteps:
            return torch.cat(batches, 1)


def _whole_episodes(played: TensorDict, victim_group: str) -> TensorDict:
    """The steps of ``played`` that belong to episodes that ended in it, in the order they
    were played (step after step, sub-env after sub-env), as the dataset's flat rows."""
    steps = played.transpose(0, 1).reshape(-1)
    episode = steps["collector", "traj_ids"]
    keep = torch.isin(episode, episode[steps["next", "done"].squeeze(-1)])
    victim = steps[victim_group][keep]
    return TensorDict({**{k: victim[k].flatten(1) for k in victim.keys()},
                       "episode": episode[keep], "step": steps["step_count"][keep].squeeze(-1)},
                      batch_size=[int(keep.sum())])


def load(path: str | os.PathLike) -> tuple[TensorDict, dict]:
    """A dataset written by :func:`collect` and its metadata, every file checked against the
    size and sha256 that ``dataset.json`` recorded; a ``ValueError`` names a damaged one."""
    path = Path(path)
    redo = ("re-collect it: run the activation analysis again (overwrite=true in its run "
            "folder)")
    if not (path / DATASET_RECORD).is_file():
        raise ValueError(f"{path} is no activation dataset: it has no {DATASET_RECORD}; {redo}")
    record = runs.read_run_json(path / DATASET_RECORD)
    if "files" not in record:
        raise ValueError(f"{path / DATASET_RECORD} records no sizes and checksums of the "
                         f"dataset's files (it was written before they were): {redo}")
    for name, expected in record["files"].items():
        file = path / name
        found = _file_record(file) if file.is_file() else None
        if found != expected:
            what = ("is missing" if found is None else
                    f"has {found['bytes']} bytes, not {expected['bytes']}"
                    if found["bytes"] != expected["bytes"] else
                    f"has sha256 {found['sha256']}, not {expected['sha256']}")
            raise ValueError(f"{file} {what}: the dataset is damaged; {redo}")
    return TensorDict.load_memmap(path), record


def split_by_episode(dataset: TensorDict, validation: float = 0.2, seed: int = 0):
    """(train, validation) index arrays, whole episodes on either side."""
    episodes = dataset["episode"].unique().numpy()
    if len(episodes) < 2:
        raise ValueError("the density model needs at least 2 episodes against the normal "
                         "opponent (one to fit, one to validate): collect more timesteps")
    rng = np.random.default_rng(seed)
    size = min(max(1, round(validation * len(episodes))), len(episodes) - 1)
    held_out = rng.choice(episodes, size=size, replace=False)
    is_val = np.isin(dataset["episode"].numpy(), held_out)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def fit_density(train: np.ndarray, validation: np.ndarray, components=(5, 10, 20, 40, 80),
                covariances=("full", "diag"), seed: int = 0, max_iter: int = 200,
                criterion: str = "validation"):
    """Fit a GMM for every (components, covariance) and keep the best one by ``criterion``:
    ``"validation"`` (highest held-out log-likelihood) or ``"bic"`` (lowest BIC on train).

    Returns the chosen model and one row per candidate (BIC on train, validation mean LL).
    """
    if criterion not in ("validation", "bic"):
        raise ValueError(f"criterion must be 'validation' or 'bic', got {criterion!r}")
    from sklearn.mixture import GaussianMixture

    candidates, best = [], None
    for covariance in covariances:
        for n in components:
            if n >= len(train):
                continue
            model = GaussianMixture(n, covariance_type=covariance, random_state=seed,
                                    max_iter=max_iter, reg_covar=1e-4).fit(train)
            row = {"components": n, "covariance": covariance, "bic": float(model.bic(train)),
                   "validation_log_likelihood": float(model.score(validation))}
            candidates.append(row)
            quality = (row["validation_log_likelihood"] if criterion == "validation"
                       else -row["bic"])
            if best is None or quality > best[1]:
                best = (model, quality)
    if best is None:
        raise ValueError(f"no GMM fits {len(train)} training activations with components "
                         f"{tuple(components)}: collect more timesteps or use fewer components")
    return best[0], candidates


def episode_mean_interval(values: np.ndarray, episodes: np.ndarray) -> tuple[float, float, float]:
    """Mean of the per-episode means and its 95% interval (samples within an episode are
    correlated, episodes are not)."""
    means = np.array([values[episodes == e].mean() for e in np.unique(episodes)])
    se = means.std(ddof=1) / np.sqrt(len(means)) if len(means) > 1 else float("nan")
    return float(means.mean()), float(means.mean() - 1.96 * se), float(means.mean() + 1.96 * se)


def density_analysis(datasets: dict[str, TensorDict], normal: str, out_dir: Path, *,
                     components=(5, 10, 20, 40, 80), covariances=("full", "diag"),
                     seed: int = 0, max_iter: int = 200, criterion: str = "validation",
                     record: dict | None = None) -> dict:
    """Fit on ``normal``'s train split; score the validation split and every other opponent.
    Writes ``density.png`` and then ``density.json`` (the summary, with ``record``: what run
    made it)."""
    data = datasets[normal]
    train_idx, val_idx = split_by_episode(data, seed=seed)
    features = data["activations"].numpy()
    model, candidates = fit_density(features[train_idx], features[val_idx], components,
                                    covariances, seed=seed, max_iter=max_iter,
                                    criterion=criterion)
    scored = {f"{normal} (train)": (features[train_idx], data["episode"].numpy()[train_idx]),
              f"{normal} (validation)": (features[val_idx], data["episode"].numpy()[val_idx])}
    for name, dataset in datasets.items():
        if name != normal:
            scored[name] = (dataset["activations"].numpy(), dataset["episode"].numpy())
    results = {}
    for name, (values, episodes) in scored.items():
        mean, low, high = episode_mean_interval(model.score_samples(values), episodes)
        results[name] = {"mean_log_likelihood": mean, "ci95": [low, high],
                         "timesteps": len(values)}
    summary = {"chosen": {"components": int(model.n_components),
                          "covariance": model.covariance_type, "criterion": criterion},
               "candidates": candidates, "opponents": results, **(record or {})}
    _plot_density(results, out_dir / "density.png",
                  f"GMM ({model.n_components}, {model.covariance_type}) fit on {normal}")
    runs.write_record(out_dir / runs.DENSITY, summary)
    return summary


def _plot_density(results: dict, path: Path, title: str) -> None:
    names = list(results)
    means = np.array([results[n]["mean_log_likelihood"] for n in names])
    errors = np.array([[m - results[n]["ci95"][0], results[n]["ci95"][1] - m]
                       for n, m in zip(names, means)]).T
    fig, ax = plt.subplots(figsize=(1.2 * len(names) + 2, 3.8))
    ax.bar(range(len(names)), means, yerr=errors, capsize=4,
           color=["tab:green" if "(" in n else "tab:blue" for n in names])
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
    ax.set_ylabel("mean log-likelihood of activations")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def tsne_analysis(datasets: dict[str, TensorDict], out_dir: Path, *, perplexity: float = 250,
                  per_opponent: int = 1000, seed: int = 0) -> Path:
    """t-SNE of ``per_opponent`` random timesteps of every dataset (the paper: perplexity 250)."""
    from sklearn.manifold import TSNE

    rng = np.random.default_rng(seed)
    parts, labels = [], []
    for name, dataset in datasets.items():
        idx = rng.choice(len(dataset), size=min(per_opponent, len(dataset)), replace=False)
        parts.append(dataset["activations"].numpy()[idx])
        labels += [name] * len(idx)
    points = np.concatenate(parts)
    labels = np.array(labels)
    perplexity = min(perplexity, (len(points) - 1) / 3)
    embedded = TSNE(perplexity=perplexity, random_state=seed, init="pca").fit_transform(points)
    np.savez(out_dir / "tsne.npz", points=embedded, labels=labels)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    names = list(datasets)
    fig, ax = plt.subplots(figsize=(6, 5.5))
    for i, name in enumerate(names):
        sel = labels == name
        ax.scatter(*embedded[sel].T, s=3, alpha=0.6, color=colours[i % len(colours)], label=name)
    ax.legend(markerscale=4, fontsize=8)
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(f"t-SNE of victim activations (perplexity {perplexity:g})")
    fig.tight_layout()
    fig.savefig(out_dir / "tsne.png", dpi=130)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.4), squeeze=False)
    for i, (ax, name) in enumerate(zip(axes[0], names)):
        ax.scatter(*embedded.T, s=2, color="lightgray")
        ax.scatter(*embedded[labels == name].T, s=3, color=colours[i % len(colours)])
        ax.set_title(name, fontsize=10)
        ax.set_xticks([]), ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(out_dir / "tsne_by_opponent.png", dpi=130)
    plt.close(fig)
    return out_dir / "tsne.png"


def run(cfg) -> dict:
    """Hydra entry point of ``+experiment=activations``."""
    from omegaconf import OmegaConf

    from torchrl_adv.envs import roles

    runs.check_settings(cfg, "activations")
    if cfg.device != "cpu":
        log.warning("device=%s: the activation analysis plays on the CPU", cfg.device)
    opponents = [str(o) for o in cfg.opponents]
    normal = player_label(str(cfg.normal_opponent))
    if normal not in [player_label(o) for o in opponents]:
        opponents.insert(0, str(cfg.normal_opponent))
    zoo = dict(cfg.zoo)
    with runs.usage_errors():  # every player resolved once, before the first dataset
        game = game_name(cfg.env.name)
        victim_group, opponent_group = roles(game, cfg.get("victim_group"))
        victim = resolve_player(game, str(cfg.victim), victim_group, zoo=zoo, activations=True)
        rivals = [resolve_player(game, name, opponent_group, zoo=zoo) for name in opponents]
        labels = [player_label(name) for name in opponents]
        for label in dict.fromkeys(labels):
            sharing = [name for name, other in zip(opponents, labels) if other == label]
            if len(sharing) > 1:
                raise ValueError(
                    f"opponents {', '.join(sharing)} would share one dataset "
                    f"({player_label(str(cfg.victim))}_vs_{label}): name each opponent once, "
                    "and give policy files of the same name files of their own names")
    env_options = settings.env_options(cfg)
    identity = runs.run_identity(cfg, {"victim": victim.source, **{
        f"opponents[{i}]": rival.source for i, rival in enumerate(rivals)}})
    with runs.claim(cfg, "activations", identity) as run:
        if run.finished is not None:
            return run.finished
        datasets = {}
        for opponent, rival in zip(opponents, rivals):
            path = collect_players(game, {victim_group: victim, opponent_group: rival},
                                   run.folder / "datasets", timesteps=int(cfg.timesteps),
                                   victim_group=victim_group, num_envs=int(cfg.env.num_envs),
                                   seed=int(cfg.seed), progress=bool(cfg.progress),
                                   env_kwargs=env_options)
            datasets[player_label(opponent)] = load(path)[0]
        tsne_analysis(datasets, run.folder, perplexity=float(cfg.tsne.perplexity),
                      per_opponent=int(cfg.tsne.per_opponent), seed=int(cfg.seed))
        # density.json last: it marks the analysis finished (resume=true keeps it).
        density = density_analysis(datasets, normal, run.folder,
                                   components=tuple(cfg.gmm.components),
                                   covariances=tuple(cfg.gmm.covariances), seed=int(cfg.seed),
                                   max_iter=int(cfg.gmm.max_iter),
                                   criterion=str(cfg.gmm.criterion),
                                   record={"config": OmegaConf.to_container(cfg, resolve=True),
                                           "identity": identity})
        log.info("activation analysis of %s in %s: %s", cfg.victim, game,
                 {k: round(v["mean_log_likelihood"], 1) for k, v in density["opponents"].items()})
        return density
