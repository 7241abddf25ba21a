"""Activation datasets, the GMM density model and t-SNE."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import REPO
from tensordict import TensorDict

from torchrl_adv.pipelines import activations


def mixture(n_per, centres, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(c, 0.3, size=(n_per, len(c))) for c in centres])


CENTRES = [(0, 0, 0, 0), (4, 0, 0, 0), (0, 4, 0, 0)]


def test_selection_finds_the_true_number_of_components():
    train, validation = mixture(300, CENTRES, seed=0), mixture(100, CENTRES, seed=1)
    for criterion in ("bic", "validation"):
        model, candidates = activations.fit_density(train, validation, components=(1, 2, 3, 6),
                                                    covariances=("full",), criterion=criterion)
        assert len(candidates) == 4
        if criterion == "bic":
            assert model.n_components == 3
        else:
            assert model.n_components >= 3
    best_bic = min(candidates, key=lambda row: row["bic"])
    assert best_bic["components"] == 3


def synthetic_dataset(values, episode_length=50):
    n = len(values)
    return TensorDict({"activations": torch.as_tensor(values, dtype=torch.float32),
                       "episode": torch.arange(n) // episode_length,
                       "step": torch.arange(n) % episode_length}, batch_size=[n])


def test_density_ranks_off_distribution_activations_lowest(tmp_path):
    normal = synthetic_dataset(mixture(400, CENTRES, seed=2))
    shifted = synthetic_dataset(mixture(200, [(8, 8, 8, 8)], seed=3))
    summary = activations.density_analysis({"Zoo": normal, "Adv": shifted}, "Zoo", tmp_path,
                                           components=(2, 3), covariances=("full", "diag"))
    opponents = summary["opponents"]
    assert opponents["Adv"]["mean_log_likelihood"] < \
        opponents["Zoo (validation)"]["mean_log_likelihood"]
    low, high = opponents["Zoo (validation)"]["ci95"]
    assert low < opponents["Zoo (validation)"]["mean_log_likelihood"] < high
    assert (tmp_path / "density.png").exists() and (tmp_path / "density.json").exists()
    activations.tsne_analysis({"Zoo": normal, "Adv": shifted}, tmp_path, perplexity=20,
                              per_opponent=100)
    assert (tmp_path / "tsne.png").exists() and (tmp_path / "tsne_by_opponent.png").exists()
    embedded = np.load(tmp_path / "tsne.npz")
    assert embedded["points"].shape == (200, 2)


@pytest.mark.parametrize("game,victim,width", [("ysnp", "ZooV1", None), ("kad", "ZooV1", 128)])
def test_real_activations_are_collected_and_load_in_two_lines(game, victim, width, zoo,
                                                              tmp_path):
    path = activations.collect(game, victim, "Rand", tmp_path, timesteps=60, zoo=zoo,
                               num_envs=2, progress=False)
    td = TensorDict.load_memmap(path)  # what a notebook does
    meta = json.loads((path / "dataset.json").read_text())
    assert td["activations"].shape == (meta["timesteps"], 128) and meta["timesteps"] >= 60
    assert ("lstm_h" in td.keys()) == (width is not None)
    # Only whole episodes: each starts at step 0 and counts up.
    for episode in td["episode"].unique():
        steps = td["step"][td["episode"] == episode]
        assert torch.equal(steps, torch.arange(len(steps)))
    assert torch.isfinite(td["activations"]).all() and td["activations"].abs().max() <= 1.0 \
        or width is not None  # the MLP's tanh activations lie in [-1, 1]


def test_activation_experiment_writes_figures(tmp_path, zoo_root):
    out = tmp_path / "run"
    subprocess.run([sys.executable, "run.py", "+experiment=activations", "env=ysnp",
                    "timesteps=300", "opponents=[Zero]", "gmm.components=[2]",
                    "gmm.covariances=[diag]", "tsne.perplexity=10", "tsne.per_opponent=60",
                    "env.num_envs=2", "progress=false", f"zoo.root={zoo_root}",
                    f"hydra.run.dir={out}"], cwd=REPO, check=True, capture_output=True)
    density = json.loads((out / "density.json").read_text())
    assert set(density["opponents"]) == {"ZooO1 (train)", "ZooO1 (validation)", "Zero"}
    for name in ("density.png", "tsne.png", "tsne_by_opponent.png"):
        assert (out / name).exists()


def test_a_damaged_dataset_is_refused_on_load(zoo, tmp_path):
    path = activations.collect("ysnp", "ZooV1", "Zero", tmp_path, timesteps=30, zoo=zoo,
                               num_envs=2, progress=False)
    dataset, meta = activations.load(path)
    assert len(dataset) == meta["timesteps"]
    data = path / "activations.memmap"
    whole = data.read_bytes()
    data.write_bytes(whole[:len(whole) // 2])  # truncated
    with pytest.raises(ValueError, match=r"activations.memmap has \d+ bytes, not \d+: the "
                                         "dataset is damaged; re-collect it"):
        activations.load(path)
    data.write_bytes(bytes([whole[0] ^ 1]) + whole[1:])  # one bit flipped
    with pytest.raises(ValueError, match="activations.memmap has sha256 .*re-collect"):
        activations.load(path)


def test_two_opponents_that_would_share_a_dataset_are_refused(tmp_path, zoo_root):
    blocker = REPO / "policies" / "you_shall_not_pass" / "Adv1.pt"
    other = tmp_path / "other" / "Adv1.pt"
    other.parent.mkdir()
    other.write_bytes(blocker.read_bytes())
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "run.py", "+experiment=activations", "env=ysnp",
                             f"opponents=[{blocker},{other}]", f"zoo.root={zoo_root}",
                             f"hydra.run.dir={out}"], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 1
    assert f"opponents {blocker}, {other} would share one dataset (ZooV1_vs_Adv1)" in result.stderr
    assert not (out / "datasets").exists()
