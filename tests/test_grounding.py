"""Grounding maps (t2f_lite.perception.grounding): the noun phrase of a segment, the map's shape and range, the
decoder's extra channel, the grounding prior and the grounding losses."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from t2f_lite.data import language as L
from t2f_lite.perception import model as M
from t2f_lite.perception.decoder import CUNDecoder
from t2f_lite.perception.encoder import EncoderConfig, SigLIPLite, tokenize_batch
from t2f_lite.perception.grounding import caption_word_mask, caption_words, grounding_map, phrase_ids
from t2f_lite.training import losses
from t2f_lite.training.demos import demos_from_records


def _words(vocab, ids):
    return [[vocab[i] for i in row if i] for row in ids.tolist()]


def test_phrase_ids_keep_the_noun_phrase_left_aligned():
    vocab = L.build_vocab()
    texts = ["Grasp the T-shirt's left sleeve and place it to the centre",
             "Lift the top left corner of the towel and put it onto the bottom hem",
             "Seize the left cuff of the slacks and drop it over the crotch"]          # unseen wording
    ids = tokenize_batch(texts, vocab, 32)
    pick, place = M.segment_masks(ids, vocab.index(L.AND))
    keep = caption_word_mask(vocab)
    assert _words(vocab, phrase_ids(ids, pick, keep)) == [
        ["the", "t", "shirt", "s", "left", "sleeve"], ["the", "top", "left", "corner", "of", "the", "towel"],
        ["the", "left", "of", "the"]]                 # "cuff", "slacks" are [UNK]: dropped, as the verb
    assert _words(vocab, phrase_ids(ids, place, keep)) == [["the", "centre"], ["the", "bottom", "hem"],
                                                           ["the", "crotch"]]
    p = phrase_ids(ids, pick, keep)
    assert p.shape == ids.shape and bool((p[:, -1] == 0).all())
    assert "grasp" not in caption_words() and "sleeve" in caption_words()
    with pytest.raises(ValueError, match="same shape"):
        phrase_ids(ids, pick[:, :5], keep)


def test_grounding_map_shape_range_and_gradient():
    torch.manual_seed(0)
    enc = SigLIPLite(EncoderConfig(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                                   mlp_ratio=2.0, embed_dim=8))
    f_o = enc.encode_image(torch.randn(3, 4, 64, 64))
    pids = torch.tensor([[2, 3, 0, 0], [4, 0, 0, 0], [0, 0, 0, 0]])      # the last row is empty
    g = grounding_map(enc, f_o, pids)
    assert g.shape == (3, 4, 4) and bool(torch.isfinite(g).all()) and bool(((g >= 0) & (g <= 1)).all())
    # K phrases per image in one pass: the same maps as one pass per phrase, and trailing padding
    # columns change nothing
    two = grounding_map(enc, f_o, torch.cat([pids, pids.flip(0)]))
    assert two.shape == (6, 4, 4)
    assert torch.allclose(two[3:], grounding_map(enc, f_o, pids.flip(0)), atol=1e-6)
    padded = torch.cat([pids, torch.zeros(3, 8, dtype=torch.long)], 1)
    assert torch.allclose(grounding_map(enc, f_o, padded), g, atol=1e-6)
    with pytest.raises(ValueError, match="phrases for 3 images"):
        grounding_map(enc, f_o, pids[:2])
    g.sum().backward()
    assert enc.dense_scale.grad is not None and torch.isfinite(enc.dense_scale.grad)


def test_decoder_ground_channel_must_match():
    dec = CUNDecoder(16, 4, 64, 4, 4, ground_channels=1)
    f = torch.randn(2, 17, 16)
    detail = torch.randn(2, 4, 16, 16)
    assert dec(f, detail, torch.rand(2, 4, 4)).shape == (2, 64, 64)
    with pytest.raises(ValueError, match="without a grounding map"):
        dec(f, detail)
    with pytest.raises(ValueError, match="ground_channels=0"):
        CUNDecoder(16, 4, 64, 4, 4)(f, detail, torch.rand(2, 4, 4))


def test_the_model_always_has_grounding_maps(tmp_path):
    """features() returns the fused tokens and the grounding maps; the model saves and loads."""
    tiny = {"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                            mlp_ratio=2.0), "d_h": 4, "channels": 4}
    ids = tokenize_batch(["Grasp the top left corner of the towel and place it to the centre"],
                         L.build_vocab(), 32)
    x = torch.randn(1, 4, 64, 64)
    m = M.build_model(tiny).eval()
    out = m.features(x, ids)
    assert len(out) == 3 and set(out[2]) == {"pick", "place", "patches"} and out[2]["pick"].shape == (1, 4, 4)
    assert m.pick_decoder.ground_channels == 1
    M.save_model(m, tmp_path / "m.pt")
    back = M.load_model(tmp_path / "m.pt")
    with torch.no_grad():
        assert torch.allclose(back(x, ids)[0], m(x, ids)[0])
        assert torch.equal(m(x, ids)[0], m.heads(x, m.features(x, ids))[0])      # forward = heads(features)


def test_grounding_loss_is_lowest_on_the_pixels():
    from t2f_lite.perception.encoder import patch_targets
    from t2f_lite.training.losses import grounding_loss

    m = M.build_model({"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1,
                                       heads=2, mlp_ratio=2.0), "d_h": 4, "channels": 4})
    pick, place = np.array([[8.0, 8.0]], np.float32), np.array([[56.0, 40.0]], np.float32)
    right = {"pick": patch_targets(torch.from_numpy(pick), 4, 16).view(1, 4, 4).clamp(0.01, 0.99),
             "place": patch_targets(torch.from_numpy(place), 4, 16).view(1, 4, 4).clamp(0.01, 0.99)}
    wrong = {"pick": right["place"], "place": right["pick"]}
    lr, lw = float(grounding_loss(m, right, pick, place)), float(grounding_loss(m, wrong, pick, place))
    assert np.isfinite(lr) and lr < lw


def test_grounding_prior_adds_weighted_log_map(tmp_path):
    """model.grounding_prior: logits + prior * log(upsampled G, floored); the same weights with
    prior 0 and 2 differ by exactly that term; a bad weight is an error;
    the prior is saved with the checkpoint."""
    tiny = {"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                            mlp_ratio=2.0), "d_h": 4, "channels": 4}
    ids = tokenize_batch(["Grasp the top left corner of the towel and place it to the centre"] * 2,
                         L.build_vocab(), 32)
    x = torch.randn(2, 4, 64, 64)
    m = M.build_model({**tiny, "prior": 2.0}).eval()
    assert m.prior == 2.0 and M.DEFAULT_CONFIG["prior"] == 4.0          # the shipped checkpoints' weight
    with torch.no_grad():
        lp2, lq2, g = m(x, ids, return_grounding=True)
        m.prior = 0.0
        lp0, lq0 = m(x, ids)
    up = torch.nn.functional.interpolate(g["pick"][:, None], size=(64, 64), mode="bilinear",
                                         align_corners=False)[:, 0]
    assert torch.allclose(lp2 - lp0, 2.0 * up.clamp_min(M.PRIOR_FLOOR).log(), atol=1e-5)
    assert torch.allclose(M.grounding_prior(lq0, g["place"], 2.0), lq2, atol=1e-5)
    assert torch.isfinite(M.grounding_prior(lp0, torch.zeros_like(g["pick"]), 2.0)).all()   # floored
    with pytest.raises(ValueError, match="finite weight >= 0"):
        M.build_model({**tiny, "prior": -1.0})
    m.prior = 2.0
    M.save_model(m, tmp_path / "m.pt")
    ck = torch.load(tmp_path / "m.pt", weights_only=True)
    assert M.load_model(tmp_path / "m.pt").prior == 2.0 and ck["config"]["prior"] == 2.0
    ck["config"]["prior"] = 0.0
    torch.save(ck, tmp_path / "off.pt")
    assert M.load_model(tmp_path / "off.pt").prior == 0.0


def test_part_grounding_loss_scores_other_keypoints(tmp_path):
    """losses.part_grounding_loss on step.part_queries: finite, deterministic in the rng, trains the
    text adapters, and lower when G sits on the drawn keypoints than elsewhere; train.run refuses
    more parts than the smallest garment has besides its pick and place parts."""
    from t2f_lite.data.dataset import make_shard
    from t2f_lite.training import step, train

    tiny = {"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                            mlp_ratio=2.0), "d_h": 4, "channels": 4}
    m = M.build_model(tiny)
    demos = demos_from_records(make_shard("train", 0, 0, 4, size=64))
    idx = np.arange(4)
    with torch.no_grad():
        patches = m.encoder.encode_image(torch.randn(4, 4, 64, 64))
    ids, uv = step.part_queries(m, demos, idx, 2, np.random.default_rng(3))
    ids_b, uv_b = step.part_queries(m, demos, idx, 2, np.random.default_rng(3))
    assert ids.shape[0] == 8 and uv.shape == (8, 2) and torch.equal(ids, ids_b) and np.array_equal(uv, uv_b)
    a = losses.part_grounding_loss(m, patches, ids, uv)
    assert torch.isfinite(a)
    a.backward()
    grads = [p.grad for n, p in m.encoder.named_parameters() if p.requires_grad and "text" in n]
    assert grads and any(g is not None and float(g.abs().sum()) > 0 for g in grads)
    # the loss is the BCE against the drawn keypoints' patches: maps on them score lower
    from t2f_lite.perception.encoder import patch_targets

    on = patch_targets(torch.from_numpy(uv), 4, 16).clamp(0.01, 0.99)
    orig = losses.grounding_map
    try:
        losses.grounding_map = lambda enc, f_o, pids, f_p=None: on.view(-1, 4, 4)
        right = float(losses.part_grounding_loss(m, patches, ids, uv))
        losses.grounding_map = lambda enc, f_o, pids, f_p=None: on.flip(0).view(-1, 4, 4)
        wrong = float(losses.part_grounding_loss(m, patches, ids, uv))
    finally:
        losses.grounding_map = orig
    assert right < wrong
    for k in (99, -1):
        with pytest.raises(ValueError, match="'grounding_parts' must be an integer between 0 and"):
            train.run(demos, tmp_path / "m.pt", {"grounding_parts": k, "steps": 1, "batch": 2}, tiny, progress=False)
    assert not (tmp_path / "m.pt").exists()
    model = train.run(demos, tmp_path / "k.pt", {"grounding_parts": 3, "steps": 1, "batch": 2}, tiny, progress=False)
    assert model.meta["train_config"]["grounding_parts"] == 3 and model.meta["steps"] == 1
