"""The deployed models: trained after the grid on every window with augmentation, or skipped
with --paper-exact (the grid's final models, the paper's method)."""

from __future__ import annotations

import json

import pytest
import torch
from _fixtures_classifier import make_hands, tiny_profile

from pipeline.classify.deployed.train import PAPER_BEST, features_source, resolve, train_recipes
from pipeline.classify.model.data import load_hands
from pipeline.classify.model.modelfile import load_model, read_meta
from pipeline.classify.model.networks import build_model, config_from_dict, weight_count
from pipeline.cli import run_commands
from study.errors import UserError

DEPLOY = {"augment": True,
          "train": {"epochs": 2, "batch_size": 16, "lr": 0.003, "windows_per_epoch": None},
          "cnn": {"config": {"kernels": [5], "filters": 3, "dense": [6, 0],
                             "dropout": [0.0, 0.0]}, "augment": {"probability": 0.7}},
          "lrcn": {"config": "selected", "train": {"epochs": 1, "block": 4}}}
AUGMENT = {"rotation_deg": 30.0, "scale": 0.1, "shift_px": 2.0, "morph_px": 1}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    base = tmp_path_factory.mktemp("deploy")
    hands = make_hands(base / "hands", people=3, frames=40)
    prof = tiny_profile(base / "tiny.json", deploy=DEPLOY, augment=AUGMENT)
    out = {}
    for mode, extra in (("deployed", ["--scheduler", "inline"]),
                        ("exact", ["--scheduler", "inline", "--paper-exact"]),
                        ("cluster", ["--scheduler", "local", "--workers", "2"])):
        argv = ["grid", "--profile", str(prof), "--hands", str(hands),
                "--work", str(base / mode / "work"), "--tables", str(base / mode / "tables"),
                "--models", str(base / mode / "models"), "--no-progress", *extra]
        assert run_commands("python -m pipeline", "", {"grid": "pipeline.classify.cli"},
                            argv) == 0
        out[mode] = base / mode
    return out


def test_deployed_models_are_trained_on_every_window_with_augmentation(run):
    meta = read_meta(run["deployed"] / "models" / "cnn.json")
    rec = meta["deploy"]
    assert rec["protocol"] == "all" and rec["source"] == "profile"
    assert rec["augment"]["rotation_deg"] == 30.0 and len(rec["train_loss"]) == 2
    assert rec["augment"]["probability"] == 0.7  # the family's own key over the profile's
    assert meta["config"]["filters"] == 3  # the deploy configuration, not the grid's (2)
    grid_final = read_meta(run["exact"] / "models" / "cnn.json")
    assert "deploy" not in grid_final and grid_final["config"]["filters"] == 2
    lrcn = read_meta(run["deployed"] / "models" / "lrcn.json")
    assert lrcn["deploy"]["augment"] == {**rec["augment"], "probability": 0.5}
    summary = json.loads((run["deployed"] / "tables" / "classifier_summary.json").read_text())
    assert lrcn["deploy"]["source"] == "grid selection"
    assert lrcn["deploy"]["cid"] == summary["selected"]["lrcn"]["cid"]
    listed = json.loads((run["deployed"] / "tables" / "deployed_models.json").read_text())
    assert set(listed["models"]) == {"cnn", "lrcn"}
    load_model(run["deployed"] / "models" / "lrcn.safetensors")
    # the thread counts that give the same weights on every run (TRAIN_THREADS)
    assert (rec["threads"], lrcn["deploy"]["threads"]) == (2, 1)


def test_a_dask_cluster_deploys_the_models_that_inline_scheduling_deploys(run):
    """On a cluster the deployed models train beside the grid's cells (the LRCN's
    configuration here is the grid's selection, so it trains after the grid as a task):
    the same weights as training them after the grid in this process. (That the cluster's
    renderings equal those made here: test_classifier_generalise.)"""
    for fam in ("cnn", "lrcn"):
        got_model = load_model(run["cluster"] / "models" / f"{fam}.safetensors")
        want_model = load_model(run["deployed"] / "models" / f"{fam}.safetensors")
        for k, v in want_model.state_dict().items():
            assert torch.equal(v, got_model.state_dict()[k]), (fam, k)
        got = read_meta(run["cluster"] / "models" / f"{fam}.json")["deploy"]
        want = read_meta(run["deployed"] / "models" / f"{fam}.json")["deploy"]
        assert got["train_loss"] == want["train_loss"] and got["cid"] == want["cid"]
    assert json.loads((run["cluster"] / "tables" / "deployed_models.json").read_text()) \
        .keys() == {"profile", "dataset_hash", "models"}


def test_paper_exact_keeps_the_tables(run):
    for name in ("cnn_top10.csv", "lrcn_top10.csv"):
        assert (run["deployed"] / "tables" / name).read_text() == \
            (run["exact"] / "tables" / name).read_text()


def test_paper_best_is_table_1_row_1_and_bad_choices_are_user_errors():
    cfg, _, source = resolve({"cnn": {"config": "paper"}}, "cnn", None)
    assert cfg.cid == "cnn_F5-5_S32_D120-80_P50-50" and source == "paper's best"
    assert weight_count(config_from_dict(PAPER_BEST["lrcn"])) == 2_189_982
    with pytest.raises(UserError):
        resolve({"cnn": {"config": "best"}}, "cnn", None)
    with pytest.raises(UserError):
        resolve({"lrcn": {}}, "lrcn", None)
    with pytest.raises(UserError, match="augmentation"):
        resolve({"cnn": {"config": "paper", "augmentation": {}}}, "cnn", None)


FROZEN = {"augment": False,
          "train": {"epochs": 2, "batch_size": 16, "lr": 0.01, "windows_per_epoch": None},
          "cnn": {"config": {"kernels": [5], "filters": 3, "dense": [6, 0],
                             "dropout": [0.0, 0.0]}},
          "lrcn": {"config": {"kernels": [5], "filters": 3, "units": 4, "dropout": [0.0, 0.0],
                              "n": 4}, "features_from": "cnn", "train": {"block": 4}}}


def _state(module):
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def test_features_from_trains_on_the_sources_frozen_conv_layers(tmp_path):
    """The LRCN's conv layers are the trained CNN's, bit for bit, after its own training;
    its LSTM and output layer learned (they left their seed's initial values)."""
    hands = load_hands(make_hands(tmp_path / "hands", people=3, frames=40))
    prof = tiny_profile(tmp_path / "tiny.json", deploy=FROZEN)
    trained = train_recipes(str(prof), hands, {}, seed=0)
    (cnn, cnn_rec), (lrcn, rec) = trained["cnn"], trained["lrcn"]
    assert list(trained) == ["cnn", "lrcn"]  # the source first, though it takes two threads
    for k, v in _state(cnn.features).items():
        assert torch.equal(v, lrcn.features.state_dict()[k])
    assert not any(p.requires_grad for p in lrcn.features.parameters())
    torch.manual_seed(0)
    fresh = build_model(lrcn.config)
    assert not torch.equal(fresh.head.weight, lrcn.head.weight)
    assert rec["features_from"] == {"family": "cnn", "cid": cnn_rec["cid"]}
    assert rec["features_frozen"] and not cnn_rec["features_frozen"]


@pytest.mark.parametrize("lrcn, match", [
    ({"config": {"kernels": [3], "filters": 3, "units": 4, "dropout": [0.0, 0.0], "n": 4},
      "features_from": "cnn"}, "conv layers must match"),
    ({"config": "selected", "features_from": "lrcn"}, "expected the other family"),
    ({"config": "selected", "features_from": "rnn"}, "expected the other family"),
])
def test_bad_features_from_is_one_user_error_before_training(tmp_path, lrcn, match):
    prof = tiny_profile(tmp_path / "tiny.json", deploy={**FROZEN, "lrcn": lrcn})
    hands = load_hands(make_hands(tmp_path / "hands", people=2, frames=20))
    selected = {"lrcn": config_from_dict({"family": "lrcn", "kernels": [5], "filters": 2,
                                          "units": 4, "dropout": [0.0, 0.0], "n": 4})}
    with pytest.raises(UserError, match=match):
        train_recipes(str(prof), hands, selected, seed=0)


def test_features_from_a_family_that_starts_from_features_is_refused():
    section = {"cnn": {"features_from": "lrcn"}, "lrcn": {"features_from": "cnn"}}
    with pytest.raises(UserError, match="trained from scratch"):
        features_source(section, "lrcn")


@pytest.mark.parametrize("remote", [False, True])
def test_deployed_models_trained_beside_the_grid_equal_those_trained_after_it(tmp_path,
                                                                               remote):
    """The grid trains the two-thread CNN before its cells and the LRCN as a task of its
    local Dask cluster (on a remote one, both as tasks): the same weights and records as
    training both in this process."""
    from distributed import Client, LocalCluster

    from pipeline.classify.background import BesideTheGrid

    hands = load_hands(make_hands(tmp_path / "hands", people=3, frames=40))
    prof = str(tiny_profile(tmp_path / "tiny.json", deploy=FROZEN))
    here = train_recipes(prof, hands, {}, seed=0)
    with LocalCluster(processes=False, n_workers=2, threads_per_worker=1,
                      dashboard_address=None) as cluster, \
            Client(cluster.scheduler_address if remote else cluster) as client:
        beside = BesideTheGrid(client, prof, hands, seed=0)
        # the CNN trained here, on two threads, unless the cluster is another machine's
        assert set(beside._futures) == ({"cnn", "lrcn"} if remote else {"lrcn"})
        got = beside.recipes({})
    assert list(got) == list(here) == ["cnn", "lrcn"]
    for fam, (model, rec) in here.items():
        got_model, got_rec = got[fam]
        for k, v in model.state_dict().items():
            assert torch.equal(v, got_model.state_dict()[k]), (fam, k)
        assert got_rec["train_loss"] == rec["train_loss"]
        assert got_rec["threads"] == rec["threads"]
        assert got_rec.get("features_from") == rec.get("features_from")
    assert BesideTheGrid(None, prof, hands, seed=0, deploy=False).recipes({}) == {}


def test_a_models_folder_deploys_the_family_chosen_on_real_hands(run, tmp_path):
    import shutil

    from pipeline.classify.deployed.load import deployed_model

    models = tmp_path / "models"
    shutil.copytree(run["deployed"] / "models", models)
    # no choice recorded (no real set present): the LRCN, as the paper deploys
    assert deployed_model(models) == models / "lrcn.safetensors"
    for reading in ("lrcn", "cnn"):  # the CNN last: its model goes below
        for fam in ("cnn", "lrcn"):
            meta = json.loads((models / f"{fam}.json").read_text())
            meta["real_data"] = {"reading": reading}
            (models / f"{fam}.json").write_text(json.dumps(meta))
        assert deployed_model(models) == models / f"{reading}.safetensors"
        assert deployed_model(models / "lrcn.safetensors") == models / "lrcn.safetensors"
    (models / "cnn.safetensors").unlink()
    with pytest.raises(UserError, match="no cnn.safetensors"):
        deployed_model(models)
