"""Rankers fitted on a labelled dataset: the template library of its rows, the split by object,
``mjxgrasp train-ranker`` and ``mg.Ranker.load(...).rank(...)``, and the metrics they are judged by."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyarrow")

import mjxgrasp as mg                                             # noqa: E402
from mjxgrasp import cli                                          # noqa: E402
from mjxgrasp.rankers import metrics                              # noqa: E402
from mjxgrasp.rankers.fit import dataset_templates, library_from_dataset, row_objects, split_by_object  # noqa: E402
from mjxgrasp.rankers.ranker import TemplateRanker                # noqa: E402

JOB = {"candidates": 6, "scenes": [{"seeds": [0, 3], "objects": 4, "support": "tray"}],
       "grippers": [{"kind": "suction", "diameter": 0.03}], "sources": [{"kind": "boxes"}, {"kind": "uniform"}]}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return mg.label(JOB, tmp_path_factory.mktemp("rankers") / "job", backend="mujoco", workers=1)


def _column(dataset, name):
    return np.array(dataset.table().column(name).to_pylist(), object)


def test_the_library_of_a_dataset_holds_its_rows_and_recognises_them(dataset):
    library = library_from_dataset(dataset)
    held = _column(dataset, "label") == "held"
    assert len(library) == len(dataset) and library.held.tolist() == held.tolist()
    assert 0 < held.sum() < len(held)
    templates, _ = dataset_templates(dataset, spec=library.spec)
    d = library.distances(templates)
    np.testing.assert_allclose(np.diag(d), 0.0, atol=1e-6)                   # each row is its own entry
    nearest_failure = np.min(np.where(~library.held[None, :], d, np.inf), axis=1)
    scores = library.scores(templates)                                      # a held row matches itself: 1 - its failures'
    np.testing.assert_allclose(scores[held], 1.0 - np.exp(-nearest_failure[held] / library.scale), atol=1e-6)
    # the entries' poses put each row's grasp back where it was, from its own template frame
    frame = np.tile(np.eye(4), (len(templates), 1, 1))
    frame[:, :3, :3], frame[:, :3, 3] = templates.rotation, templates.origin
    placed = frame @ library.pose
    grasps = dataset.grasps()
    np.testing.assert_allclose(placed[:, :3, 3], grasps.position[templates.grasp], atol=1e-5)
    np.testing.assert_allclose(placed[:, :3, :3], grasps.rotation[templates.grasp], atol=1e-5)


def test_the_split_is_by_object_and_deterministic(dataset):
    train, validation = split_by_object(dataset, 0.3, seed=1)
    objects = row_objects(dataset)
    known = _column(dataset, "object_hash") != ""
    np.testing.assert_array_equal(objects[known], _column(dataset, "object_hash")[known])
    assert np.all(objects != "")                              # rows without an object go to the nearest one
    assert not set(objects[train]) & set(objects[validation])
    assert sorted(np.concatenate([train, validation]).tolist()) == list(range(len(dataset)))
    again = split_by_object(dataset, 0.3, seed=1)
    assert again[0].tolist() == train.tolist()
    with pytest.raises(ValueError, match="^validation: expected a fraction between 0 and 1"):
        split_by_object(dataset, 1.5)


def test_train_ranker_writes_a_model_that_reranks_candidates(dataset, tmp_path, capsys):
    model = tmp_path / "templates.npz"
    assert cli.main(["train-ranker", str(dataset.path), "--kind", "templates", "--out", str(model)]) == 0
    text = capsys.readouterr().out
    assert "held-out objects" in text and "plain score" in text and "AUC" in text
    ranker = mg.Ranker.load(model)
    assert isinstance(ranker, TemplateRanker) and ranker.kind == "templates"
    report = ranker.provenance["validation"]
    assert report["train_rows"] + report["validation_rows"] == len(dataset)
    assert ranker.provenance["manifest_sha256"] and len(ranker.provenance["manifest_sha256"]) == 64
    scene = dataset.scene(0)
    frame = mg.remove_support(scene.render_depth())                     # the objects, as a robot sees them
    cup = mg.SuctionCup(diameter=0.03)
    candidates = mg.suction_grasps(frame, cup, top_k=8)
    ranked = ranker.rank(candidates, frame)
    assert len(ranked) == candidates.n_valid and np.all(np.diff(ranked.score) <= 0)
    assert np.all(np.isfinite(ranked.score)) and np.all(np.abs(ranked.score) <= 1.0)
    with pytest.raises(ValueError, match="^gripper: expected the library's gripper"):
        ranker.rank(candidates, frame, gripper=mg.ParallelJaw.franka())


def test_training_and_loading_name_bad_input(dataset, tmp_path, capsys):
    from mjxgrasp.rankers.train import train_ranker

    with pytest.raises(ValueError, match="^gripper: expected one of the dataset's grippers"):
        train_ranker(dataset, gripper="jaw-franka")
    with pytest.raises(ValueError, match="^kind: expected one of"):
        train_ranker(dataset, kind="forest")
    np.savez(tmp_path / "other.npz", meta='{"kind": "someone-elses-model"}')
    with pytest.raises(ValueError, match="^path: expected a model of a known kind"):
        mg.Ranker.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="^path: expected a ranker model file"):
        mg.Ranker.load(tmp_path / "junk.npz")
    assert cli.main(["train-ranker", str(tmp_path), "--out", str(tmp_path / "m.npz")]) == 2
    assert "error: path: expected a dataset folder" in capsys.readouterr().err


def test_metrics_on_known_cases():
    held = np.array([True, True, False, False])
    assert metrics.roc_auc([4, 3, 2, 1], held) == 1.0 and metrics.roc_auc([1, 2, 3, 4], held) == 0.0
    assert metrics.roc_auc([1, 1, 1, 1], held) == 0.5                      # ties count half
    assert metrics.roc_auc([3, 1, 2, 0], held) == 0.75                     # 3 of the 4 pairs in order
    assert np.isnan(metrics.roc_auc([1, 2], [True, True]))
    cal = metrics.calibration([0.05, 0.05, 0.95, 0.95], [False, False, True, False], bins=10)
    assert cal["count"][0] == 2 and cal["count"][9] == 2
    assert cal["ece"] == pytest.approx((2 * 0.05 + 2 * 0.45) / 4)
    groups = np.array([0, 0, 0, 1, 1, 1])
    ok = np.array([False, False, True, False, True, False])
    score = np.array([3.0, 2.0, 1.0, 1.0, 3.0, 2.0])
    assert metrics.top_k(score, ok, groups, 1)[:2] == (1, 2) and metrics.top_k(score, ok, groups, 3)[:2] == (2, 2)
    with pytest.raises(ValueError, match="^probability: expected probabilities in"):
        metrics.calibration([1.5], [True])


def _synthetic(n, seed):
    """Features of n rows in 6 groups ("objects"); held where x0 - 0.5 x3 > 0.2: a known rule."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 10)).astype(np.float32)
    return x, x[:, 0] - 0.5 * x[:, 3] > 0.2, np.arange(n) % 6


def test_the_network_learns_a_synthetic_rule_and_training_is_deterministic():
    from mjxgrasp.rankers.features import FeatureSpec
    from mjxgrasp.rankers.network import NetworkConfig, NetworkRanker, fit_network, predict

    x, y, group = _synthetic(1800, 0)
    fit, stop, test = group < 4, group == 4, group == 5
    config = NetworkConfig(hidden=(16,), epochs=200, patience=20, seed=3)
    params, mean, std, history = fit_network(x[fit], y[fit], x[stop], y[stop], config)
    p = predict(params, mean, std, x[test])
    assert np.mean((p > 0.5) == y[test]) >= 0.97 and metrics.roc_auc(p, y[test]) >= 0.995
    assert 0 < history["best_epoch"] < history["epochs"] <= config.epochs
    again = fit_network(x[fit], y[fit], x[stop], y[stop], config)[0]
    assert all(np.array_equal(a, b) for pair in zip(params, again) for a, b in zip(*pair))   # same seed, same model
    other = fit_network(x[fit], y[fit], x[stop], y[stop], NetworkConfig(hidden=(16,), epochs=5, seed=4))[0]
    assert not np.array_equal(other[0][0], params[0][0])
    with pytest.raises(ValueError, match="^spec: expected a feature spec of the model's 10 inputs"):
        NetworkRanker(params, mean, std, FeatureSpec(), mg.SuctionCup())
    with pytest.raises(ValueError, match="^x: expected an \\(N, 10\\) array"):
        predict(params, mean, std, x[:, :4])


def test_a_network_model_round_trips_and_names_bad_files(dataset, tmp_path, capsys):
    from mjxgrasp.rankers.network import NetworkRanker

    path = tmp_path / "network.npz"
    assert cli.main(["train-ranker", str(dataset.path), "--kind", "network", "--out", str(path)]) == 0
    assert "calibration  ECE" in capsys.readouterr().out
    assert (tmp_path / "network.reliability.png").stat().st_size > 0
    loaded = mg.Ranker.load(path)
    report = loaded.provenance["validation"]
    assert 0.0 <= report["calibration"]["ece"] <= 1.0 and sum(report["calibration"]["count"]) == report["validation_rows"]
    ranker = NetworkRanker(loaded.params, loaded.mean, loaded.std, loaded.spec, loaded.gripper)
    assert isinstance(loaded, NetworkRanker) and loaded.provenance["validation"]["kind"] == "network"
    frame = mg.remove_support(dataset.scene(0).render_depth())
    candidates = mg.suction_grasps(frame, mg.SuctionCup(diameter=0.03), top_k=8)
    a, b = ranker.rank(candidates, frame, source="suction"), loaded.rank(candidates, frame, source="suction")
    np.testing.assert_array_equal(a.score, b.score)
    assert np.all(np.diff(a.score) <= 0) and np.all((a.score >= 0) & (a.score <= 1))
    with pytest.raises(ValueError, match="^gripper: expected the model's gripper"):
        ranker.rank(candidates, frame, gripper=mg.ParallelJaw.franka())
    import json

    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["features"]["names_sha"] = "0" * 16                              # a model of other features
    arrays["meta"] = json.dumps(meta)
    np.savez(tmp_path / "other_features.npz", **arrays)
    with pytest.raises(ValueError, match="^feature_spec: expected the features of this version"):
        mg.Ranker.load(tmp_path / "other_features.npz")


@pytest.fixture(scope="module")
def uniform_dataset(tmp_path_factory):
    """256 cup trials of uniform surface candidates on 16 trays: the candidates' own score is 0
    throughout, so the plain ranking is chance (AUC 0.5)."""
    job = {"candidates": 16, "scenes": [{"seeds": [0, 16], "objects": 4, "support": "tray"}],
           "grippers": [{"kind": "suction", "diameter": 0.03}], "sources": [{"kind": "uniform"}]}
    return mg.label(job, tmp_path_factory.mktemp("uniform") / "job", backend="mujoco", workers=2)


def test_the_network_ranks_held_out_objects_above_the_plain_score(uniform_dataset):
    """On two splits by object (measured on a 2-core CPU, 2026-12-18: AUC 0.556 and 0.645 against
    the plain score's 0.5), the network's mean AUC on the held-out objects is above the plain
    ranking's."""
    from mjxgrasp.rankers.train import train_ranker

    auc, plain = [], []
    for seed in (0, 1):
        _, report = train_ranker(uniform_dataset, "network", seed=seed)
        auc.append(report["ranker"]["auc"])
        plain.append(report["plain_score"]["auc"])
    assert plain == [0.5, 0.5]
    assert np.mean(auc) > np.mean(plain), auc
