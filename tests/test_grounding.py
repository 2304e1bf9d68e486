"""Grounding maps (t2f_lite.grounding): the noun phrase of a segment, the map's shape and range, the
decoder's extra channel, and old checkpoints without it."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from t2f_lite import language as L
from t2f_lite import model as M
from t2f_lite.decoder import CUNDecoder
from t2f_lite.encoder import EncoderConfig, SigLIPLite, tokenize_batch
from t2f_lite.grounding import caption_word_mask, caption_words, grounding_map, phrase_ids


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


def test_models_with_and_without_grounding(tmp_path):
    tiny = {"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                            mlp_ratio=2.0), "d_h": 4, "channels": 4}
    ids = tokenize_batch(["Grasp the top left corner of the towel and place it to the centre"],
                         L.build_vocab(), 32)
    x = torch.randn(1, 4, 64, 64)
    for grounding in (True, False):
        m = M.build_model({**tiny, "grounding": grounding}).eval()
        out = m.features(x, ids)
        assert len(out) == (3 if grounding else 2)
        if grounding:
            assert set(out[2]) == {"pick", "place"} and out[2]["pick"].shape == (1, 4, 4)
        M.save_model(m, tmp_path / "m.pt")
        back = M.load_model(tmp_path / "m.pt")
        assert back.grounding == grounding
        with torch.no_grad():
            assert torch.allclose(back(x, ids)[0], m(x, ids)[0])
    # a checkpoint written before the option existed (no "grounding" key) loads without maps
    ck = torch.load(tmp_path / "m.pt", weights_only=True)
    ck["config"].pop("grounding")
    torch.save(ck, tmp_path / "old.pt")
    assert M.load_model(tmp_path / "old.pt").grounding is False


def test_grounding_loss_is_lowest_on_the_pixels():
    from t2f_lite.encoder import patch_targets
    from t2f_lite.train import grounding_loss

    m = M.build_model({"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1,
                                       heads=2, mlp_ratio=2.0), "d_h": 4, "channels": 4})
    pick, place = np.array([[8.0, 8.0]], np.float32), np.array([[56.0, 40.0]], np.float32)
    right = {"pick": patch_targets(torch.from_numpy(pick), 4, 16).view(1, 4, 4).clamp(0.01, 0.99),
             "place": patch_targets(torch.from_numpy(place), 4, 16).view(1, 4, 4).clamp(0.01, 0.99)}
    wrong = {"pick": right["place"], "place": right["pick"]}
    lr, lw = float(grounding_loss(m, right, pick, place)), float(grounding_loss(m, wrong, pick, place))
    assert np.isfinite(lr) and lr < lw
