"""DAgger's data step (training/dagger.py): the expert's pixels on the model's own states, in the
demonstration folder format."""
import json

import numpy as np
import pytest
import torch

from t2f_lite.commands.main import main
from t2f_lite.data import language as L
from t2f_lite.data.dataset import (CONDITIONS, TRAIN_SPLITS, check_train_split, episode_plan,
                                   expert_pixels, load_shard, make_shard)
from t2f_lite.data.protocol import pixels_to_table
from t2f_lite.data.tasks import oracle_action, unseen_combinations
from t2f_lite.io import sha256
from t2f_lite.perception.model import CHECKPOINTS, load_model, predict
from t2f_lite.sim.cloth import copy_cloth, is_covered, make_garment, pick_place
from t2f_lite.sim.garments import keypoint_names
from t2f_lite.sim.metrics import mpd
from t2f_lite.sim.rendering import render
from t2f_lite.training import dagger
from t2f_lite.training.demos import load_demos

N = 8


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return dagger.generate("full", tmp_path_factory.mktemp("dagger") / "full", N, seed=0, condition="full",
                           workers=1, progress=False)


@pytest.fixture(scope="module")
def model():
    torch.set_num_threads(1)
    return load_model("full")


def test_folder_is_a_demonstration_folder(folder):
    index = json.loads((folder / "index.json").read_text())
    demos = load_demos(folder)
    assert index["n"] == N == len(demos["rgb"]) and index["condition"] == "full"
    check_train_split(demos, "full training", TRAIN_SPLITS)          # what train --full checks
    assert set(demos["condition"]) == {"full"}
    assert index["dagger"]["checkpoint"] == "full"
    assert index["dagger"]["checkpoint_sha256"] == sha256(CHECKPOINTS["full"])
    assert not list(folder.glob(".*"))                               # no temporary file left
    for d, name in zip(index["demos"], demos["pick_part"]):
        assert d["step"] >= 1 and d["pick_part"] == name              # the flat first state is not recorded


def test_records_are_the_expert_on_the_models_own_states(folder, model):
    """An independent replay of shard 0: the same episodes, the model acting at every step, the
    steps whose pick part its folds buried (covered, where the expert's state shows it) skipped; each
    recorded state's labels are expert_pixels on the replayed state, the model's recorded pixels
    are predict on the stored observation, and every recorded state differs from the expert's
    state at that step of the same episode."""
    index = json.loads((folder / "index.json").read_text())
    shard = load_shard(folder, "shard_00000.npz")
    rng = np.random.default_rng([0, CONDITIONS.index("full"), 0, dagger.STREAM])
    row, k, away, stacks = 0, 0, 0, 0
    while row < N:
        task, garment, steps, gseed = episode_plan("full", 0, k, rng)
        k += 1
        cloth = make_garment(garment, gseed)
        expert = make_garment(garment, gseed)                        # the expert's own run, for comparison
        expert_states = [copy_cloth(expert)]
        for sub in steps:
            pick_place(expert, *oracle_action(expert, sub))
            expert_states.append(copy_cloth(expert))
        for i, sub in enumerate(steps):
            rgb, depth = render(cloth)
            text = L.instruction(sub.pick, sub.place, garment, "seen", rng)
            act = predict(model, rgb, depth, text)
            buried = is_covered(cloth, cloth.keypoints[sub.pick]) and \
                not is_covered(expert_states[i], expert_states[i].keypoints[sub.pick])
            if i > 0 and not buried and row < N:
                d = index["demos"][row]
                assert (d["seed"], d["step"], d["instruction"], d["task"]) == (gseed, i, text, task)
                assert np.array_equal(shard["rgb"][row], rgb) and np.array_equal(shard["depth"][row], depth)
                pick_px, place_px = expert_pixels(cloth, sub, depth)
                assert np.array_equal(shard["pick"][row], pick_px) and np.array_equal(shard["place"][row], place_px)
                assert np.allclose(d["model_pick"], act["pick"]) and np.allclose(d["model_place"], act["place"])
                stacks += bool(shard["covered"][row, keypoint_names(garment).index(sub.pick)])  # DSF, TF
                assert mpd(cloth.pos, expert_states[i].pos) > 0             # the model's state, not the expert's
                away += mpd(cloth.pos, expert_states[i].pos) > 0.005
                row += 1
            pick_place(cloth, pixels_to_table(act["pick"], depth), pixels_to_table(act["place"], depth))
    assert stacks >= 1, "no recorded step grasps a stack, as DSF's and TF's second steps do"
    assert away >= 1, "no recorded state is more than 5 mm from the expert's: the rollout looks like the expert's"
    # DAgger's episodes are not the expert folder's of the same seed
    assert not {d["seed"] for d in index["demos"]} & {r["seed"] for r in make_shard("full", 0, 0, N)}


def test_deterministic_and_the_same_in_forked_workers(tmp_path, monkeypatch):
    monkeypatch.setattr(dagger, "SHARD_SIZE", 3)                      # 2 shards of 3: the forked pool runs
    one = dagger.generate("full", tmp_path / "one", 6, seed=2, condition="open", workers=1, progress=False)
    two = dagger.generate("full", tmp_path / "two", 6, seed=2, condition="open", workers=2, progress=False)
    a, b = (json.loads((f / "index.json").read_text()) for f in (one, two))
    assert len(a["shards"]) == 2 and a["demos"] == b["demos"] and a["shards"] == b["shards"]
    assert {d["task"] for d in a["demos"]} == {"open"} and a["condition"] == "open"
    for s in a["shards"]:
        x, y = load_shard(one, s["file"]), load_shard(two, s["file"])
        assert all(np.array_equal(x[key], y[key]) for key in x)


def test_train_condition_skips_unseen_steps(tmp_path):
    out = dagger.generate("benchmark", tmp_path / "t", 4, seed=0, condition="train", workers=1, progress=False)
    demos = json.loads((out / "index.json").read_text())["demos"]
    assert len(demos) == 4 and {d["condition"] for d in demos} == {"train"}
    assert not {(d["garment"], d["pick_part"], d["place_part"]) for d in demos} & unseen_combinations()
    check_train_split(load_demos(out))                               # the benchmark kind accepts it


def test_bad_input(tmp_path, capsys):
    with pytest.raises(ValueError, match="condition must be one of"):
        dagger.generate("full", tmp_path / "x", 4, condition="SI")
    with pytest.raises(ValueError, match="n must be a positive integer"):
        dagger.generate("full", tmp_path / "x", 0)
    with pytest.raises(ValueError, match="workers"):
        dagger.generate("full", tmp_path / "x", 4, workers=0)
    with pytest.raises(FileNotFoundError, match="no perception checkpoint"):
        dagger.generate(tmp_path / "missing.pt", tmp_path / "x", 4)
    other = tmp_path / "other.pt"
    torch.save({"format": "something else"}, other)
    with pytest.raises(ValueError, match="not a t2f_lite perception checkpoint"):
        dagger.generate(other, tmp_path / "x", 4)
    assert not (tmp_path / "x").exists()                              # refused before any folder
    assert main(["dagger", "--checkpoint", "full", "--out", str(tmp_path / "y"), "--n", "0"]) == 2
    assert "n must be a positive integer" in capsys.readouterr().err
    assert main(["dagger", "--checkpoint", "full", "--out", str(tmp_path / "y"), "--n", "2",
                 "--condition", "UT"]) == 2                           # argparse's choices
