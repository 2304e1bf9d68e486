"""The training step (step.make_batch, step.step_loss), its configuration (train.TRAIN_DEFAULTS,
train's --set KEY=VALUE), the loss curve a run records, and the keypoint targets the dataset stores
(dataset.keypoint_targets)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from t2f_lite.commands.train import parse_settings
from t2f_lite.data.dataset import episode, gaussian_heatmap, keypoint_targets, make_shard
from t2f_lite.data.tasks import SubTask
from t2f_lite.perception import model as M
from t2f_lite.sim.cloth import make_garment
from t2f_lite.sim.garments import keypoint_names
from t2f_lite.sim.rendering import render
from t2f_lite.training import losses, step, train
from t2f_lite.training.demos import demos_from_records

TINY = {"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                        mlp_ratio=2.0, embed_dim=8, max_len=32), "d_h": 4, "channels": 4}


def test_keypoint_targets_on_a_flat_and_a_folded_garment():
    """On a flat garment every part is in sight and its place pixel is its own pixel (within a
    pixel); after folding the left sleeve onto the right one the left sleeve covers something."""
    cloth = make_garment("tshirt", 3)
    rgb, depth = render(cloth)
    targets, covered = keypoint_targets(cloth, depth)
    names = keypoint_names("tshirt")
    recs = episode("tshirt", (SubTask("left_sleeve", "right_sleeve"), SubTask("bottom_left", "left_shoulder")), 3)
    assert not covered.any() and np.all(np.isnan(targets[len(names):]))
    assert np.nanmax(np.abs(targets[:len(names)] - recs[0]["keypoints"][:len(names)])) < 1.0
    assert np.array_equal(recs[0]["targets"], targets) and np.array_equal(recs[0]["covered"], covered)
    assert recs[1]["covered"].any()                      # the second state has a fold over some part
    # the expert's own place pixel is its place part's target (gamma 1)
    j = names.index("left_shoulder")
    assert np.allclose(recs[1]["place"], recs[1]["targets"][j])


def test_set_parses_config_values_with_their_defaults_types():
    assert parse_settings(["prior=0", "grounding_parts=0", "mirror_detail=false", "peft=lora"]) == \
        {"prior": 0.0, "grounding_parts": 0, "mirror_detail": False, "peft": "lora"}
    assert parse_settings(["mirror_detail=ON"]) == {"mirror_detail": True} and parse_settings([]) == {}
    for bad, msg in (("prior", "KEY=VALUE"), ("encoder=1", "KEY=VALUE"), ("nope=1", "KEY=VALUE"), ("relabel=0.5", "KEY=VALUE"),
                     ("prior=x", "takes a float"), ("grounding_parts=1.5", "takes a int"),
                     ("mirror_detail=maybe", "takes a bool")):
        with pytest.raises(ValueError, match=msg):
            parse_settings([bad])


def test_batch_targets_are_the_datasets_heatmaps_and_the_step_loss_adds_up():
    """make_batch's Gaussian targets are dataset.gaussian_heatmap of the demonstrations' pixels (the
    one function that makes them); step_loss is eq. 14 plus the grounding terms, and its marks come
    in order."""
    demos = demos_from_records(make_shard("train", 0, 0, 6, size=64))
    model = M.build_model(TINY)
    idx = np.array([0, 2, 5])
    cfg = train.step_config(train.TRAIN_DEFAULTS)
    batch = step.make_batch(model, demos, idx, np.random.default_rng(0), cfg)
    for key in ("pick", "place"):
        want = np.stack([gaussian_heatmap(demos[key][i], 64) for i in idx])
        assert np.array_equal(batch[f"gt_{key}"].numpy(), want)
    assert batch["part_ids"].shape[0] == 3 * cfg["grounding_parts"]
    marks = []
    loss, parts = step.step_loss(model, batch, cfg, mark=marks.append)
    assert marks == ["encoder", "decoders", "losses"]
    assert parts["total"] == pytest.approx(parts["heatmap"] + parts["grounding"] + parts["parts"], rel=1e-6)
    assert float(loss.detach()) == parts["total"] and parts["heatmap"] > losses.heatmap_loss_floor(64)
    none = step.make_batch(model, demos, idx, np.random.default_rng(0), {**cfg, "grounding_parts": 0})
    assert "part_ids" not in none and step.step_loss(model, none, cfg)[1]["parts"] == 0.0


def test_heatmap_loss_floor_is_the_targets_entropy():
    t = torch.from_numpy(gaussian_heatmap(np.array([[32.0, 32.0]]), 64)).double()
    at_target = float(losses.heatmap_loss(torch.logit(t.clamp(1e-12, 1 - 1e-12)), torch.logit(t.clamp(1e-12, 1 - 1e-12)),
                                          t, t))
    assert at_target == pytest.approx(losses.heatmap_loss_floor(64), rel=1e-4)
    assert float(losses.heatmap_loss(torch.zeros(1, 64, 64), torch.zeros(1, 64, 64), t.float(), t.float())) > at_target


def test_a_run_records_its_loss_curve_and_held_out_loss(tmp_path):
    """train.run keeps a held-out slice (<= 5 %) out of training, scores it every HELDOUT_EVERY
    steps and at the end, and records the curve and the training configuration in the meta."""
    demos = demos_from_records(make_shard("train", 0, 0, 40, size=64))
    trained, held = train.heldout_split(40, 0)
    assert len(held) == 2 and not set(trained) & set(held) and len(trained) + len(held) == 40
    assert len(train.heldout_split(19, 0)[1]) == 0
    m = train.run(demos, tmp_path / "m.pt", {"steps": 3, "batch": 4}, TINY, progress=False)
    curve = m.meta["curve"]
    assert curve["every"] == train.CURVE_EVERY and len(curve["train"]) == 1
    assert [s for s, _ in curve["heldout"]] == [3] and curve["heldout"][0][1] > curve["floor"] > 0
    assert m.meta["n_heldout"] == 2 and m.meta["n_demos"] == 38
    assert m.meta["train_config"]["lr"] == train.TRAIN_DEFAULTS["lr"] and m.meta["train_config"]["steps"] == 3
    assert M.load_model(tmp_path / "m.pt").meta["curve"] == curve
