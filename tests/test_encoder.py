"""SigLIP-lite (t2f_lite.perception.encoder, training.pretrain): shapes, the losses against hand
computation, seen-only captions."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from t2f_lite.data import language as L
from t2f_lite.perception.encoder import (
    Attention,
    EncoderConfig,
    SigLIPLite,
    dense_phrase_loss,
    patch_targets,
    rgbd_to_tensor,
    sigmoid_loss,
    softmax_loss,
    tokenize_batch,
)
from t2f_lite.perception.peft import DoRALinear, inject_adapters
from t2f_lite.training import captions, pretrain

TINY = EncoderConfig(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                     mlp_ratio=2.0, embed_dim=8, max_len=12)


def _tiny():
    torch.manual_seed(0)
    return SigLIPLite(TINY)


def test_shapes_of_both_towers():
    enc = _tiny()
    x = torch.randn(3, 4, 64, 64)
    ids = tokenize_batch(["grasp the top left corner and place it", "the towel", "left"],
                         L.build_vocab(), TINY.max_len)
    f_l, f_o = enc(x, ids)
    assert f_o.shape == (3, 16, 16)          # (B, P = 4 x 4, D)
    assert f_l.shape == (3, 12, 16)          # (B, T, D)
    img, txt = enc.image_embedding(f_o), enc.text_embedding(f_l, ids)
    assert img.shape == txt.shape == (3, 8)
    assert torch.allclose(img.norm(dim=1), torch.ones(3), atol=1e-5)
    assert torch.isfinite(f_l).all() and torch.isfinite(f_o).all()


def test_bad_image_shape_is_a_clear_error():
    with pytest.raises(ValueError, match="RGB-D"):
        _tiny().encode_image(torch.randn(1, 3, 64, 64))


def test_siglip_init_and_sigmoid_loss_matches_facts_formula():
    enc = _tiny()
    assert math.isclose(float(enc.logit_scale.detach()), math.log(10.0), rel_tol=1e-6)
    assert float(enc.logit_bias.detach()) == -10.0
    g = torch.Generator().manual_seed(1)
    img = torch.nn.functional.normalize(torch.randn(5, 8, generator=g, dtype=torch.float64), dim=1)
    txt = torch.nn.functional.normalize(torch.randn(5, 8, generator=g, dtype=torch.float64), dim=1)
    tp, b = torch.tensor(math.log(10.0), dtype=torch.float64), torch.tensor(-10.0, dtype=torch.float64)
    got = float(sigmoid_loss(img, txt, tp, b))
    # FACTS.md: loss = -mean over images of sum_j log sigmoid(z_ij (t x_i.y_j + b)), by hand loops
    want = 0.0
    for i in range(5):
        for j in range(5):
            z = 1.0 if i == j else -1.0
            logit = 10.0 * float(img[i] @ txt[j]) - 10.0
            want += -math.log(1.0 / (1.0 + math.exp(-z * logit)))
    assert math.isclose(got, want / 5, rel_tol=1e-10)


def test_softmax_loss_matches_clip_by_hand():
    g = torch.Generator().manual_seed(2)
    img = torch.nn.functional.normalize(torch.randn(4, 6, generator=g, dtype=torch.float64), dim=1)
    txt = torch.nn.functional.normalize(torch.randn(4, 6, generator=g, dtype=torch.float64), dim=1)
    tp = torch.tensor(0.3, dtype=torch.float64)
    logits = (math.exp(0.3) * img @ txt.T).numpy()
    rows = np.mean([-(logits[i, i] - np.log(np.exp(logits[i]).sum())) for i in range(4)])
    cols = np.mean([-(logits[i, i] - np.log(np.exp(logits[:, i]).sum())) for i in range(4)])
    assert math.isclose(float(softmax_loss(img, txt, tp)), 0.5 * (rows + cols), rel_tol=1e-10)
    # with the identity as the positives matrix it is the same loss
    assert math.isclose(float(softmax_loss(img, txt, tp, torch.eye(4, dtype=torch.bool))),
                        0.5 * (rows + cols), rel_tol=1e-10)


def test_dense_phrase_loss_is_per_patch_bce():
    g = torch.Generator().manual_seed(3)
    patches = torch.nn.functional.normalize(torch.randn(2, 9, 4, generator=g, dtype=torch.float64), dim=-1)
    phrases = torch.nn.functional.normalize(torch.randn(2, 2, 4, generator=g, dtype=torch.float64), dim=-1)
    target = torch.rand(2, 2, 9, generator=g, dtype=torch.float64)
    tp, b = torch.tensor(math.log(10.0), dtype=torch.float64), torch.tensor(-10.0, dtype=torch.float64)
    got = float(dense_phrase_loss(patches, phrases, target, tp, b))
    want = 0.0
    for i in range(2):
        for k in range(2):
            for p in range(9):
                s = 1 / (1 + math.exp(-(10.0 * float(phrases[i, k] @ patches[i, p]) - 10.0)))
                y = float(target[i, k, p])
                want += -(y * math.log(s) + (1 - y) * math.log(1 - s))
    assert math.isclose(got, want / 4, rel_tol=1e-9)


def test_patch_targets_peak_at_the_patch_of_the_pixel():
    t = patch_targets(torch.tensor([[40.0, 8.0]]), grid=4, patch=16)   # u = 40 (column 2), v = 8 (row 0)
    assert t.shape == (1, 16)
    assert int(t.argmax()) == 0 * 4 + 2


def test_rgbd_normalisation():
    rgb = np.full((8, 8, 3), 255, np.uint8)
    depth = np.full((8, 8), 0.996, np.float32)          # one 4 mm layer above the 1 m table
    x = rgbd_to_tensor(rgb, depth)
    assert x.shape == (4, 8, 8)
    assert torch.allclose(x[:3], torch.full((3, 8, 8), 2.0))
    assert torch.allclose(x[3], torch.full((8, 8), 0.2), atol=1e-4)


def test_attention_layers_are_dora_targets():
    enc = inject_adapters(_tiny(), "dora", r=2, alpha=4.0)
    attn = [m for m in enc.modules() if isinstance(m, Attention)]
    assert len(attn) == TINY.vision_layers + TINY.text_layers
    assert all(isinstance(a.q_proj, DoRALinear) and isinstance(a.v_proj, DoRALinear)
               and not isinstance(a.k_proj, DoRALinear) for a in attn)


def test_pretraining_captions_use_seen_words_only():
    rng = np.random.default_rng(0)
    unseen_only = {w for v in L.PARTS.values() for p in v["unseen"] for w in L.words(p)} \
        | {w for v in L.GARMENT_WORDS.values() for p in v["unseen"] for w in L.words(p)}
    unseen_only -= set(L.seen_lexicon())
    assert unseen_only                                        # e.g. "midpoint", "washcloth"
    parts = sorted(L.PARTS)
    for _ in range(50):
        g = ["towel", "tshirt", "trousers"][int(rng.integers(3))]
        p, q = parts[int(rng.integers(len(parts)))], parts[int(rng.integers(len(parts)))]
        for caps in captions.make_captions([g], [p], [q], rng):
            for c in caps:
                assert captions.caption_words_are_seen(c), c
                assert not set(L.words(c)) & unseen_only, c
                assert " and " not in f" {c} "                # a caption is never an instruction


def test_keypoint_captions_name_other_parts_at_their_pixels():
    from t2f_lite.sim.garments import keypoint_names

    rng = np.random.default_rng(3)
    kp = np.arange(2 * 9 * 2, dtype=np.float32).reshape(2, 9, 2)
    names, uv = captions.extra_keypoints(["tshirt", "towel"], ["right_sleeve", "top_left"],
                                         ["centre", "bottom_left"], kp, 3, rng)
    assert uv.shape == (2, 3, 2)
    for i, (g, p, q) in enumerate([("tshirt", "right_sleeve", "centre"), ("towel", "top_left", "bottom_left")]):
        assert len(set(names[i])) == 3 and not {p, q} & set(names[i])
        for j, n in enumerate(names[i]):
            assert np.array_equal(uv[i, j], kp[i, keypoint_names(g).index(n)])
    caps = captions.make_captions(["tshirt", "towel"], ["right_sleeve", "top_left"], ["centre", "bottom_left"],
                                  rng, names)
    assert len(caps) == 1 + 2 + 3 and all(len(c) == 2 for c in caps)
    for cs in caps:
        for c in cs:
            assert captions.caption_words_are_seen(c) and " and " not in f" {c} ", c
    # a caption names its part (one of the part's seen phrasings)
    assert any(ph in caps[3][0] for ph in L.PARTS[names[0][0]]["seen"])


def test_pretraining_is_deterministic_and_resumes(tmp_path):
    """The same seed gives the same encoder; a run of 1 step resumed to 2 ends where a run of 2
    steps does; a resumed run with another loss or seed is refused; a checkpoint records its run."""
    from t2f_lite.data.dataset import make_shard
    from t2f_lite.training.demos import demos_from_records

    demos = demos_from_records(make_shard("train", 0, 0, 6, size=64))
    a = pretrain.run(demos, tmp_path / "a.pt", steps=2, batch=4, config=TINY, progress=False, threads=1)
    b = pretrain.run(demos, tmp_path / "b.pt", steps=1, batch=4, config=TINY, progress=False, threads=1)
    assert b["step"] == 1
    b = pretrain.run(demos, tmp_path / "b.pt", steps=2, batch=4, config=TINY, progress=False, threads=1)    # resumed
    assert a["step"] == b["step"] == 2 and len(a["history"]) == 2
    for k in a["state_dict"]:
        assert torch.allclose(a["state_dict"][k], b["state_dict"][k], atol=1e-6), k
    saved = torch.load(tmp_path / "a.pt", weights_only=True)
    assert saved["format"] == pretrain.FORMAT and saved["step"] == 2 and saved["loss_kind"] == "sigmoid"
    assert saved["seed"] == 0 and saved["config"] == TINY.to_dict()
    assert not {"captions", "outcomes"} & set(saved)
    with pytest.raises(ValueError, match="pretrained with loss=sigmoid seed=0; resuming with loss=softmax "
                                         "seed=0 would mix runs"):
        pretrain.run(demos, tmp_path / "b.pt", steps=3, batch=4, config=TINY, progress=False, loss="softmax", threads=1)
    with pytest.raises(ValueError, match="resuming with loss=sigmoid seed=1"):
        pretrain.run(demos, tmp_path / "b.pt", steps=3, batch=4, config=TINY, progress=False, seed=1, threads=1)
    c = pretrain.run(demos, tmp_path / "c.pt", steps=2, batch=4, config=TINY, progress=False, seed=1, threads=1)
    assert any(not torch.equal(a["state_dict"][k], c["state_dict"][k]) for k in a["state_dict"])
    enc_cfg, sd = pretrain.load_backbone(tmp_path / "a.pt")       # what `train --init` reads
    assert enc_cfg == TINY.to_dict() and all(torch.equal(sd[k], a["state_dict"][k]) for k in sd)


def test_pretrain_cli_joins_data_folders(tmp_path, capsys, monkeypatch):
    """`pretrain --data A B` pretrains on both folders (demos.concat_demos), as `train --data A B`;
    the torch threads are set before the command (`python -m t2f_lite --threads 1 pretrain ...`)."""
    monkeypatch.setenv("T2F_THREADS", "2")                 # main sets it; restored after the test
    from t2f_lite.commands.main import main
    from t2f_lite.data.dataset import generate

    generate(tmp_path / "a", 3, seed=1, workers=1, progress=False)
    generate(tmp_path / "b", 2, seed=2, workers=1, progress=False)
    rc = main(["--threads", "1", "pretrain", "--data", str(tmp_path / "a"), str(tmp_path / "b"), "--steps",
               "1", "--batch", "4", "--out", str(tmp_path / "s.pt")])
    out = capsys.readouterr().out
    assert rc == 0 and f"loaded 5 demonstrations from {tmp_path / 'a'}, {tmp_path / 'b'}" in out
    assert "pretrained SigLIP-lite (sigmoid) for 1 steps" in out
    ck = torch.load(tmp_path / "s.pt", weights_only=True)
    assert ck["step"] == 1 and ck["loss_kind"] == "sigmoid"
    assert main(["pretrain", "--threads", "1"]) == 2                    # --threads goes before the command
    assert "unrecognized arguments: --threads" in capsys.readouterr().err
