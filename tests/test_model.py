"""The assembled perception module: predict, checkpoints, determinism, the DoRA parameter budget."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from t2f_lite.commands import train as train_command
from t2f_lite.commands.bench import bench_options
from t2f_lite.data.dataset import make_shard
from t2f_lite.perception import model as M
from t2f_lite.perception.peft import DoRALinear, trainable_parameters
from t2f_lite.training import diagnostics, train
from t2f_lite.training.demos import concat_demos, demos_from_records, load_demos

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
    from t2f_lite.perception.encoder import tokenize_batch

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
    for wrong in (depth * 1e30, -depth, np.zeros_like(depth)):
        with pytest.raises(ValueError, match=r"depth must be metres .* in \(0, 2\]"):
            M.predict(m, rgb, wrong, text)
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
    ck = torch.load(path, weights_only=True)
    for name, broken, match in (("noconf", {"format": M.FORMAT}, "needs a 'config' dict"),
                                ("strconf", {**ck, "config": "x"}, "needs a 'config' dict"),
                                ("badenc", {**ck, "config": {**ck["config"], "encoder": {"dim": -3}}},
                                 "config this version cannot build"),
                                ("nan", {**ck, "state_dict": {k: v.clone().fill_(float("nan"))
                                                              if v.is_floating_point() else v
                                                              for k, v in ck["state_dict"].items()}},
                                 "non-finite weights")):
        torch.save(broken, tmp_path / f"{name}.pt")
        with pytest.raises(ValueError, match=match):
            M.load_model(tmp_path / f"{name}.pt")


def test_tiny_training_is_deterministic_and_resumes(tmp_path, demos, monkeypatch):
    """The same seed gives the same weights; a run interrupted after its step-2 checkpoint and
    resumed by the same command ends with the same weights, bit for bit."""
    save = train.save_model

    def keep_step_2(model, out, meta, extra=None):     # the checkpoint an interrupted run leaves
        written = save(model, out, meta, extra)
        if meta["steps"] == 2 and Path(out).name == "a.pt":
            shutil.copy(out, tmp_path / "c.pt")
        return written

    monkeypatch.setattr(train, "save_model", keep_step_2)
    a = train.run(demos, tmp_path / "a.pt", TINY, steps=4, batch=4, progress=False, save_every=2)
    monkeypatch.setattr(train, "save_model", save)
    b = train.run(demos, tmp_path / "b.pt", TINY, steps=4, batch=4, progress=False, save_every=2)
    assert torch.load(tmp_path / "c.pt", weights_only=True)["train_state"]["step"] == 2
    c = train.run(demos, tmp_path / "c.pt", TINY, steps=4, batch=4, progress=False, save_every=2)  # resumed
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k
        assert torch.equal(sa[k], sc[k]), k
    init = M.build_model(TINY).state_dict()
    changed = any(not torch.equal(sa[k], init[k]) for k in sa)
    assert changed                                         # training moved the trainable weights
    assert a.meta["steps"] == 4


@pytest.mark.parametrize("name", list(M.CHECKPOINTS))
def test_shipped_checkpoints_load_with_their_model_cards(name):
    path = M.CHECKPOINTS[name]
    assert path.is_file(), f"the shipped checkpoint {path} is missing (it is tracked in git)"
    m = M.load_model(name)
    assert path.stat().st_size <= 10 * 1024 * 1024 and m.path == path
    t, n = trainable_parameters(m)
    assert 100.0 * t / n <= 5.0
    assert m.meta.get("kind", "benchmark") == name            # the benchmark one predates the key
    # its model card (assets/<name>.json) belongs to it and carries the measured figures
    import json

    info = json.loads(path.with_suffix(".json").read_text())
    assert info["train_steps"] == m.meta["steps"] and info["seed"] == m.meta["seed"]
    assert any(c.startswith("python -m t2f_lite train") for c in info["commands"])
    assert info["kind"] == name and info["wording"]
    ev = info["evaluation_50_episodes"]
    conditions = ("SI", "UI", "UT") if name == "benchmark" else ("open",)
    assert set(conditions) <= set(ev) and all(0 <= ev[c]["avg"]["sr"] <= 100 for c in conditions)


def test_checkpoints_by_name_path_or_default(tmp_path):
    """load_model / predict take "benchmark", "full", a path, or None (the full one); a missing one
    is a FileNotFoundError that lists the names."""
    assert M.checkpoint_path(None) == M.CHECKPOINTS[M.DEFAULT_CHECKPOINT] == M.CHECKPOINTS["full"]
    assert M.checkpoint_path("benchmark") == M.CHECKPOINTS["benchmark"]
    assert M.checkpoint_path(str(M.CHECKPOINTS["benchmark"])) == M.CHECKPOINTS["benchmark"]
    with pytest.raises(FileNotFoundError, match="benchmark, full"):
        M.checkpoint_path(tmp_path / "none.pt")
    d = make_shard("SI", 0, 0, 1)[0]
    out = M.predict(None, d["rgb"], d["depth"], d["instruction"])          # the default, cached
    assert M.cached_model(None) is M.cached_model("full")
    again = M.predict(M.load_model("full"), d["rgb"], d["depth"], d["instruction"])
    assert out["pick"] == again["pick"] and out["place"] == again["place"]


def test_ablation_pixel_table_and_markdown():
    from t2f_lite.experiments import ablate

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
    from t2f_lite.commands.main import main

    missing = str(tmp_path / "missing.pt")
    assert main(["train", "--init", missing, "--steps", "1"]) == 2
    assert f"no checkpoint at {missing}" in capsys.readouterr().out
    (tmp_path / "damaged.pt").write_bytes(b"not a checkpoint")
    assert main(["train", "--init", str(tmp_path / "damaged.pt"), "--steps", "1"]) == 2
    assert "is damaged or not a t2f_lite checkpoint" in capsys.readouterr().err


def test_fine_tuning_options_default_to_the_init_checkpoint(tmp_path, demos):
    """`train --init CK` keeps CK's prior, part loss and mirror option unless a flag says otherwise;
    a fresh run takes DEFAULT_CONFIG's."""
    def given(*flags):
        return train_command.tune_options(train_command.parser().parse_args(["--init", "ck.pt", *flags]))

    assert given() == {}
    assert given("--prior", "2", "--no-mirror-detail") == {"prior": 2.0, "mirror_detail": False}
    assert given("--mirror-detail", "--grounding-parts", "1") == {"mirror_detail": True, "grounding_parts": 1}
    cfg = {**TINY, "prior": 4.0, "grounding_parts": 3, "mirror_detail": True}
    train.run(demos, tmp_path / "base.pt", cfg, steps=1, batch=4, progress=False)
    ck = torch.load(tmp_path / "base.pt", weights_only=True)
    kept = train.init_config(ck, given())
    assert (kept["prior"], kept["grounding_parts"], kept["mirror_detail"]) == (4.0, 3, True)
    off = train.init_config(ck, given("--no-mirror-detail", "--prior", "0"))
    assert (off["prior"], off["grounding_parts"], off["mirror_detail"]) == (0.0, 3, False)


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
    """demos.concat_demos (`train --data A B`): arrays and lists joined in order; a key one part
    lacks is dropped."""
    both = concat_demos([demos, demos])
    assert len(both["rgb"]) == 2 * len(demos["rgb"]) == len(both["instruction"])
    assert np.array_equal(both["pick"][len(demos["rgb"]):], demos["pick"])
    no_kp = {k: v for k, v in demos.items() if k != "keypoints"}
    assert "keypoints" not in concat_demos([demos, no_kp])
    with pytest.raises(ValueError, match="at least one"):
        concat_demos([])


def test_training_options_are_checked_before_any_work(tmp_path, demos, capsys):
    """train.run / pretrain.run / the CLIs: a wrong number names the option and what is allowed."""
    from t2f_lite.commands.main import main
    from t2f_lite.training import pretrain

    for kwargs, match in (({"steps": 0}, "steps must be an integer >= 1"),
                          ({"steps": 1, "batch": 0}, "batch must be"),
                          ({"steps": 1, "save_every": 0}, "save-every must be"),
                          ({"steps": 1, "threads": 0}, "threads must be"),
                          ({"minutes": -1.0}, "minutes must be a number > 0"),
                          ({"steps": 1, "lr": float("nan")}, "lr must be"),
                          ({"steps": 1, "seed": -2}, "seed must be")):
        with pytest.raises(ValueError, match=match):
            train.run(demos, tmp_path / "m.pt", TINY, progress=False, **kwargs)
        with pytest.raises(ValueError, match=match):
            pretrain.run(demos, tmp_path / "s.pt", progress=False, **kwargs)
    assert not (tmp_path / "m.pt").exists() and not (tmp_path / "s.pt").exists()
    assert main(["train", "--out", str(tmp_path), "--steps", "1"]) == 2
    assert "is a folder" in capsys.readouterr().out
    assert main(["ablate", "--cells", "bogus"]) == 2
    assert "allowed: none lora" in capsys.readouterr().err
    with pytest.raises(ValueError, match="max-demos must be"):
        load_demos(tmp_path, 0)


def test_bench_pixels_distances(demos):
    """diagnostics.pixel_distances (bench pixels): per demonstration, finite distances of the action pixels
    and of the grounding map's peaks to the expert's pixels; a perfect prediction would be 0."""
    from t2f_lite.bench import pixels

    m = M.build_model(TINY).eval()
    e = {k: v.numpy() for k, v in diagnostics.pixel_distances(m, demos, batch=3).items()}
    n = len(demos["rgb"])
    assert all(e[k].shape == (n,) and np.isfinite(e[k]).all() and (e[k] >= 0).all()
               for k in ("pick", "place", "g_pick", "g_place"))
    assert e["pick"].max() <= 64 * np.sqrt(2)
    assert bench_options("pixels", pixels.__doc__, ["--n", "5", "--seed", "2"]) == {
        "fast": False, "checkpoint": "benchmark", "n": 5, "seed": 2}
    with pytest.raises(ValueError, match="--n must be"):
        pixels.run(n=0)


def test_occluders_lay_flaps_on_copies(demos):
    """occluders.occlude_batch: p = 0 returns the inputs untouched and draws nothing; p = 1 draws a
    flap on each image (at most one), one layer above the cloth, clear of the pick pixel, on copies
    (the inputs stay as they were); the same generator seed gives the same images; a probability
    outside [0, 1] is refused. The labels are not its business: make_batch keeps them."""
    from t2f_lite.sim.camera import CAMERA_HEIGHT_M
    from t2f_lite.sim.cloth import THICKNESS_M
    from t2f_lite.training.occluders import PICK_CLEAR_PX, occlude_batch

    rgb, depth, pick = demos["rgb"][:4], demos["depth"][:4], demos["pick"][:4]
    rgb0, depth0 = rgb.copy(), depth.copy()
    garments = demos["garment"][:4]
    rng = np.random.default_rng(0)
    same = occlude_batch(rgb, depth, garments, pick, 0.0, rng)
    assert same[0] is rgb and same[1] is depth
    assert rng.integers(1 << 30) == np.random.default_rng(0).integers(1 << 30)     # nothing drawn
    a = occlude_batch(rgb, depth, garments, pick, 1.0, np.random.default_rng(5))
    b = occlude_batch(rgb, depth, garments, pick, 1.0, np.random.default_rng(5))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    size = rgb.shape[1]
    yy, xx = np.mgrid[0:size, 0:size]
    drawn = 0
    for i in range(4):
        changed = np.any(a[0][i] != rgb[i], axis=-1) | (a[1][i] != depth[i])
        if not changed.any():
            continue
        drawn += 1
        assert (depth[i][changed] < CAMERA_HEIGHT_M - 1e-6).all()            # on the cloth only
        assert np.allclose(a[1][i][changed], depth[i][changed].min() - THICKNESS_M)
        near = (xx - pick[i, 0]) ** 2 + (yy - pick[i, 1]) ** 2 <= (PICK_CLEAR_PX * size / 224) ** 2
        assert not (changed & near).any()
    assert drawn >= 2
    assert np.array_equal(rgb0, rgb) and np.array_equal(depth0, depth)       # inputs not modified
    with pytest.raises(ValueError, match="probability in \\[0, 1\\]"):
        occlude_batch(rgb, depth, garments, pick, 1.5, rng)


def test_a_run_saved_before_a_new_config_key_still_resumes(tmp_path, demos):
    """A resumable checkpoint without a key added later (LEGACY_DEFAULTS, e.g. "occluders") resumes."""
    train.run(demos, tmp_path / "r.pt", TINY, steps=2, batch=4, progress=False)
    ck = torch.load(tmp_path / "r.pt", weights_only=True)
    del ck["config"]["occluders"]
    torch.save(ck, tmp_path / "r.pt")
    assert train.run(demos, tmp_path / "r.pt", TINY, steps=3, batch=4, progress=False).meta["steps"] == 3
