"""Relabelled queries (train.relabel_queries, the full kind only), the keypoint targets the dataset
stores for them (dataset.keypoint_targets), and train's --set KEY=VALUE."""
from __future__ import annotations

import numpy as np
import pytest

from t2f_lite.commands.train import parse_settings
from t2f_lite.data.dataset import episode, keypoint_targets, make_shard
from t2f_lite.data.tasks import SubTask
from t2f_lite.sim.cloth import make_garment
from t2f_lite.sim.garments import keypoint_names
from t2f_lite.sim.rendering import render
from t2f_lite.training import train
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


def test_relabelled_queries_name_parts_in_sight_with_their_pixels():
    demos = demos_from_records(make_shard("open", 1, 0, 12, size=64))
    idx = np.arange(12)
    parts, pick, place = train.relabel_queries(demos, idx, 1.0, np.random.default_rng(0))
    assert len(parts) == 12
    for j, (a, b) in enumerate(parts):
        names = keypoint_names(demos["garment"][j])
        ia, ib = names.index(a), names.index(b)
        assert a != b and not demos["covered"][j, ia]
        assert np.array_equal(pick[j], demos["keypoints"][j, ia]) and np.array_equal(place[j], demos["targets"][j, ib])
    same = train.relabel_queries(demos, idx, 0.0, np.random.default_rng(0))       # p = 0: the demonstrations' own
    assert same[0] == [(demos["pick_part"][i], demos["place_part"][i]) for i in idx]
    assert np.array_equal(same[1], demos["pick"]) and np.array_equal(same[2], demos["place"])
    with pytest.raises(ValueError, match="targets"):
        train.relabel_queries({k: v for k, v in demos.items() if k != "targets"}, idx, 0.5, np.random.default_rng(0))


def test_only_the_full_kind_trains_with_relabelled_queries(tmp_path):
    records = make_shard("train", 0, 0, 4, size=64)
    demos = demos_from_records(records)
    with pytest.raises(ValueError, match="only the full kind"):
        train.run(demos, tmp_path / "b.pt", {**TINY, "relabel": 0.5}, steps=1, batch=4, progress=False, threads=1)
    with pytest.raises(ValueError, match=r"probability in \[0, 1\]"):
        train.run(demos, tmp_path / "c.pt", {**TINY, "relabel": 1.5}, steps=1, batch=4, progress=False, threads=1,
                  kind="full")
    m = train.run(demos, tmp_path / "f.pt", {**TINY, "relabel": 0.5}, steps=2, batch=4, progress=False, threads=1,
                  kind="full")
    assert m.config["relabel"] == 0.5 and m.meta["kind"] == "full" and m.meta["steps"] == 2


def test_set_parses_config_values_with_their_defaults_types():
    assert parse_settings(["prior=0", "grounding_parts=0", "mirror_detail=false", "peft=lora", "relabel=0.5"]) == \
        {"prior": 0.0, "grounding_parts": 0, "mirror_detail": False, "peft": "lora", "relabel": 0.5}
    assert parse_settings(["mirror_detail=ON"]) == {"mirror_detail": True} and parse_settings([]) == {}
    for bad, msg in (("prior", "KEY=VALUE"), ("encoder=1", "KEY=VALUE"), ("nope=1", "KEY=VALUE"),
                     ("prior=x", "takes a float"), ("grounding_parts=1.5", "takes a int"),
                     ("mirror_detail=maybe", "takes a bool")):
        with pytest.raises(ValueError, match=msg):
            parse_settings([bad])
