"""The assembled perception module: predict, checkpoints, determinism, the DoRA parameter budget."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from t2f_lite import model as M
from t2f_lite import train
from t2f_lite.dataset import make_shard
from t2f_lite.peft import DoRALinear, trainable_parameters
from t2f_lite.train import demos_from_records

TINY_ENC = dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                mlp_ratio=2.0, embed_dim=8, max_len=32)
TINY = {"encoder": TINY_ENC, "d_h": 4, "channels": 4}


@pytest.fixture(scope="module")
def demos():
    return demos_from_records(make_shard("train", 0, 0, 8, size=64))


def test_default_model_dora_budget():
    m = M.build_model()
    t, n = trainable_parameters(m)
    assert 100.0 * t / n <= 5.0, (t, n)
    doras = [mod for mod in m.encoder.modules() if isinstance(mod, DoRALinear)]
    cfg = m.config["encoder"]
    assert len(doras) == 2 * (cfg["vision_layers"] + cfg["text_layers"])     # q and v of every layer
    assert all(not p.requires_grad for d in doras for p in d.base.parameters())


def test_segment_masks_split_at_and():
    m = M.build_model(TINY)
    from t2f_lite.encoder import tokenize_batch

    ids = tokenize_batch(["Grasp the left leg of the trousers and place it on the right leg"], m.vocab, 32)
    pick, place = M.segment_masks(ids, m.and_id)
    words = [m.vocab[i] for i in ids[0].tolist()]
    assert [w for w, k in zip(words, pick[0].tolist()) if k] == ["grasp", "the", "left", "leg", "of",
                                                                   "the", "trousers"]
    assert [w for w, k in zip(words, place[0].tolist()) if k] == ["place", "it", "on", "the", "right", "leg"]


def test_predict_outputs_and_bad_inputs(demos):
    m = M.build_model(TINY).eval()
    rgb, depth, text = demos["rgb"][0], demos["depth"][0], demos["instruction"][0]
    out = M.predict(m, rgb, depth, text)
    assert out["heat_pick"].shape == out["heat_place"].shape == (64, 64)
    assert 0 <= out["pick"][0] < 64 and 0 <= out["place"][1] < 64
    # the pixel is the heatmap's argmax refined inside its 13 x 13 window (decoder.refine_pixel)
    for key in ("pick", "place"):
        heat = out["heat_" + key]
        v, u = np.unravel_index(int(heat.argmax()), heat.shape)
        assert abs(out[key][0] - u) <= 6 and abs(out[key][1] - v) <= 6
    with pytest.raises(ValueError, match="uint8"):
        M.predict(m, rgb.astype(np.float32), depth, text)
    with pytest.raises(ValueError, match=r"\(64, 64, 3\)"):
        M.predict(m, rgb[:32], depth, text)
    with pytest.raises(ValueError, match="depth"):
        M.predict(m, rgb, depth[:, :10], text)
    with pytest.raises(ValueError, match="NaN"):
        M.predict(m, rgb, np.full_like(depth, np.nan), text)
    with pytest.raises(ValueError, match="'and'"):
        M.predict(m, rgb, depth, "Grasp the top left corner of the towel")
    pol = M.model_policy(m)
    pick, place = pol(rgb, depth, text)
    assert pick == out["pick"] and place == out["place"]


def test_checkpoint_roundtrip_and_damaged_file(tmp_path, demos):
    m = M.build_model(TINY).eval()
    path = M.save_model(m, tmp_path / "p.pt", {"note": "test"})
    m2 = M.load_model(path)
    assert m2.meta == {"note": "test"} and m2.config == m.config
    a = M.predict(m, demos["rgb"][1], demos["depth"][1], demos["instruction"][1])
    b = M.predict(m2, demos["rgb"][1], demos["depth"][1], demos["instruction"][1])
    assert np.allclose(a["heat_place"], b["heat_place"])
    bad = tmp_path / "bad.pt"
    bad.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ValueError, match="damaged"):
        M.load_model(bad)
    with pytest.raises(FileNotFoundError):
        M.load_model(tmp_path / "missing.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a t2f_lite perception checkpoint"):
        M.load_model(tmp_path / "other.pt")


def test_tiny_training_is_deterministic_and_resumes(tmp_path, demos):
    a = train.run(demos, tmp_path / "a.pt", TINY, steps=4, batch=4, progress=False)
    b = train.run(demos, tmp_path / "b.pt", TINY, steps=4, batch=4, progress=False)
    c = train.run(demos, tmp_path / "c.pt", TINY, steps=2, batch=4, progress=False)
    c = train.run(demos, tmp_path / "c.pt", TINY, steps=4, batch=4, progress=False)   # resumed
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    changed = False
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k
        assert torch.allclose(sa[k], sc[k], atol=1e-4), k     # resumed: equal up to rounding
    init = M.build_model(TINY).state_dict()
    changed = any(not torch.equal(sa[k], init[k]) for k in sa)
    assert changed                                         # training moved the trainable weights
    assert a.meta["steps"] == 4


def test_shipped_checkpoint_loads_if_present():
    if not M.SHIPPED.is_file():
        pytest.skip("no shipped checkpoint yet")
    m = M.load_model()
    assert M.SHIPPED.stat().st_size <= 10 * 1024 * 1024
    t, n = trainable_parameters(m)
    assert 100.0 * t / n <= 5.0
    # its record (assets/perception.json) belongs to it and carries the measured table I figures
    import json

    info = json.loads(M.SHIPPED.with_suffix(".json").read_text())
    assert info["train_steps"] == m.meta["steps"] and info["seed"] == m.meta["seed"]
    assert any(c.startswith("python -m t2f_lite train") for c in info["commands"])
    ev = info["evaluation_50_episodes"]
    assert {"SI", "UI", "UT"} <= set(ev) and all(0 <= ev[c]["avg"]["sr"] <= 100 for c in ("SI", "UI", "UT"))


def test_ablation_pixel_table_and_markdown():
    from t2f_lite import ablate

    held = ablate.heldout_demos(n=3, seed=0, size=64)
    assert set(held) == {"SI", "UT"} and held["UT"]["rgb"].shape == (3, 64, 64, 3)
    px = ablate.pixel_table(M.build_model(TINY).eval(), held)
    assert set(px) == {"SI", "UT"}
    assert all(np.isfinite(px[c][k]) for c in px for k in ("pick_median_px", "place_median_px"))
    table = {c: {t: {"sr": 50.0} for t in ("DSF", "DTF", "FCIF", "TSF", "TF")} for c in ("SI", "UI", "UT")}
    text = ablate.markdown({"dora": {"table": table, "steps": 7, "trainable_pct": 4.4, "pixels": px,
                                     "context": 5}}, 1.0, 2, 0, 100)
    assert "| SigLIP-lite (sigmoid) | Cross-Attn | 50.0" in text and "| DoRA | 4.40 |" in text
    row = f"| DoRA (sigmoid, cross) | 5 | {px['SI']['pick_median_px']:.1f} |"
    assert row in text and "dora 7" in text


def test_fine_tuning_starts_from_the_init_checkpoint(tmp_path, demos):
    base = train.run(demos, tmp_path / "base.pt", TINY, steps=2, batch=4, progress=False)
    ck = torch.load(tmp_path / "base.pt", weights_only=True)
    # the init checkpoint's architecture, this run's loss options
    cfg = train.init_config(ck, {"prior": 2.0, "grounding_parts": 1, "peft": "dora"})
    assert cfg["prior"] == 2.0 and cfg["grounding_parts"] == 1
    assert cfg["encoder"] == base.config["encoder"] and cfg["fusion"] == base.config["fusion"]
    with pytest.raises(ValueError, match="fusion = 'cross'.*'transformer'"):
        train.init_config(ck, {"fusion": "transformer"})
    with pytest.raises(ValueError, match="not a t2f_lite perception checkpoint"):
        train.init_config({"format": "other"}, {})
    # zero learning rate: the fine-tuned weights are the init weights, not a fresh build
    same = train.run(demos, tmp_path / "ft0.pt", cfg, steps=1, batch=4, lr=0.0, progress=False,
                     init=ck["state_dict"])
    fresh = M.build_model(cfg).state_dict()
    sd = same.state_dict()
    assert all(torch.equal(sd[k], ck["state_dict"][k]) for k in sd)
    assert any(not torch.equal(sd[k], fresh[k]) for k in sd)
    ft = train.run(demos, tmp_path / "ft.pt", cfg, steps=2, batch=4, progress=False, init=ck["state_dict"])
    assert M.load_model(tmp_path / "ft.pt").prior == 2.0 and ft.meta["steps"] == 2
    bad = {k: v for k, v in ck["state_dict"].items() if "decoder" not in k}
    with pytest.raises(ValueError, match="init weights do not match"):
        train.run(demos, tmp_path / "bad.pt", cfg, steps=1, batch=4, progress=False, init=bad)


def test_train_cli_init_errors_are_clear(tmp_path, capsys):
    from t2f_lite.cli import main

    missing = str(tmp_path / "missing.pt")
    assert main(["train", "--init", missing, "--steps", "1"]) == 2
    assert f"no checkpoint at {missing}" in capsys.readouterr().out
    (tmp_path / "damaged.pt").write_bytes(b"not a checkpoint")
    assert main(["train", "--init", str(tmp_path / "damaged.pt"), "--steps", "1"]) == 2
    assert "is damaged or not a t2f_lite checkpoint" in capsys.readouterr().err


def test_mirror_detail_option_roundtrip(tmp_path):
    m = M.build_model({**TINY, "mirror_detail": True})
    assert m.detail.mirror and all(b.mirror for b in m.detail.context)
    M.save_model(m, tmp_path / "m.pt")
    assert M.load_model(tmp_path / "m.pt").detail.mirror
    # a checkpoint from before the option has no key: loaded with the kernels as trained
    ck = torch.load(tmp_path / "m.pt", weights_only=True)
    del ck["config"]["mirror_detail"]
    torch.save(ck, tmp_path / "old.pt")
    assert not M.load_model(tmp_path / "old.pt").detail.mirror
    # fine-tuning may switch it on (no parameter changes shape)
    assert train.init_config(ck, {"mirror_detail": True})["mirror_detail"] is True


def test_concat_demos_joins_folders(demos):
    """train.concat_demos (`train --data A B`): arrays and lists joined in order; a key one part
    lacks is dropped."""
    both = train.concat_demos([demos, demos])
    assert len(both["rgb"]) == 2 * len(demos["rgb"]) == len(both["instruction"])
    assert np.array_equal(both["pick"][len(demos["rgb"]):], demos["pick"])
    no_kp = {k: v for k, v in demos.items() if k != "keypoints"}
    assert "keypoints" not in train.concat_demos([demos, no_kp])
    with pytest.raises(ValueError, match="at least one"):
        train.concat_demos([])
