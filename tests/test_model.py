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
    run4 = {"steps": 4, "batch": 4, "save_every": 2}
    a = train.run(demos, tmp_path / "a.pt", run4, TINY, progress=False)
    monkeypatch.setattr(train, "save_model", save)
    b = train.run(demos, tmp_path / "b.pt", run4, TINY, progress=False)
    assert torch.load(tmp_path / "c.pt", weights_only=True)["train_state"]["step"] == 2
    c = train.run(demos, tmp_path / "c.pt", run4, TINY, progress=False)  # resumed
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

    from t2f_lite.data.protocol import wilson_interval
    from t2f_lite.training.recipes import recipe_commands

    text = path.with_suffix(".json").read_text()
    info = json.loads(text)
    assert len(text.splitlines()) <= 80                       # a card is short; long tables live beside it
    assert info["train_steps"] == m.meta["steps"] and info["seed"] == m.meta["seed"]
    assert info["recipe"] == recipe_commands(name)            # exactly its recipe's commands
    assert not any(p in text for p in ("/work/", "/tmp/", "/root/", "/home/"))    # no machine paths
    assert info["kind"] == name and info["wording"] and info["recipe_time_s"]["total"] > 0
    assert info["config"] == {k: v for k, v in m.config.items() if k != "vocab"}
    ev = json.loads((path.parent / info["evaluation_file"]).read_text())
    conditions = ("SI", "UI", "UT") if name == "benchmark" else ("open",)
    assert set(conditions) <= set(ev)
    for c in conditions:
        avg, summary = ev[c]["avg"], info["evaluation_summary"][c]
        assert 0 <= avg["sr"] <= 100 and avg["sr_ci"][0] <= avg["sr"] <= avg["sr_ci"][1]
        assert summary["sr"] == round(avg["sr"], 1) and summary["n_steps"] == avg["n_steps"]
        for row, cell in ev[c].items():                        # each row's interval is its own count's
            if row != "avg":
                k = round(cell["sr"] * cell["n_steps"] / 100)
                assert np.allclose(cell["sr_ci"], wilson_interval(k, cell["n_steps"]))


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
    from t2f_lite.data.protocol import average_cell, wilson_interval

    cell = {"sr": 50.0, "sr_ci": wilson_interval(5, 10), "n_steps": 10, "episodes": 10}
    table = {c: {t: dict(cell) for t in ("DSF", "DTF", "FCIF", "TSF", "TF")} for c in ("SI", "UI", "UT")}
    for c in table:
        table[c]["avg"] = average_cell([table[c][t] for t in ("DSF", "DTF", "FCIF", "TSF", "TF")])
    assert table["SI"]["avg"]["n_steps"] == 50 and table["SI"]["avg"]["sr"] == 50.0
    text = ablate.markdown({"dora": {"table": table, "steps": 7, "trainable_pct": 4.4, "pixels": px}},
                           10, 2, 100)
    lo, hi = wilson_interval(25, 50)              # five rows of 10 steps: the effective count is 50
    avg = f"50.0 [{lo:.1f}, {hi:.1f}] (n 50)"
    assert f"| II, III | DoRA (the quick recipe) | 4.40 | 10 | {avg} | {avg} | {avg} | 50.0 |" in text   # episodes 10
    assert f"{train.TRAIN_DEFAULTS['steps']} steps, seed 2, 100 training demonstrations" in text
    assert "with 10 episodes per task" in text
    row = f"| DoRA (the quick recipe) | {px['SI']['pick_median_px']:.1f} | {px['SI']['place_median_px']:.1f} |"
    assert row in text
    with pytest.raises(ValueError, match="--episodes must be >= 10"):
        ablate.check_cells(["dora"], ablate.MIN_EPISODES - 1)
    with pytest.raises(ValueError, match="allowed: dora none"):
        ablate.check_cells([], 10)


def test_fine_tuning_starts_from_the_init_checkpoint(tmp_path, demos):
    base = train.run(demos, tmp_path / "base.pt", {"steps": 2, "batch": 4}, TINY, progress=False)
    ck = torch.load(tmp_path / "base.pt", weights_only=True)
    # the init checkpoint's architecture, this run's shape-free options
    cfg = train.init_config(ck, {"prior": 2.0, "mirror_detail": False, "peft": "dora"})
    assert cfg["prior"] == 2.0 and cfg["mirror_detail"] is False
    assert cfg["encoder"] == base.config["encoder"] and cfg["fusion"] == base.config["fusion"]
    with pytest.raises(ValueError, match="fusion = 'cross'.*'transformer'"):
        train.init_config(ck, {"fusion": "transformer"})
    with pytest.raises(ValueError, match="not a t2f_lite perception checkpoint"):
        train.init_config({"format": "other"}, {})
    # zero learning rate: the fine-tuned weights are the init weights, not a fresh build
    same = train.run(demos, tmp_path / "ft0.pt", {"steps": 1, "batch": 4, "lr": 0.0}, cfg, progress=False,
                     init=ck["state_dict"])
    fresh = M.build_model(cfg).state_dict()
    sd = same.state_dict()
    assert all(torch.equal(sd[k], ck["state_dict"][k]) for k in sd)
    assert any(not torch.equal(sd[k], fresh[k]) for k in sd)
    ft = train.run(demos, tmp_path / "ft.pt", {"steps": 2, "batch": 4}, cfg, progress=False, init=ck["state_dict"])
    assert M.load_model(tmp_path / "ft.pt").prior == 2.0 and ft.meta["steps"] == 2
    bad = {k: v for k, v in ck["state_dict"].items() if "decoder" not in k}
    with pytest.raises(ValueError, match="init weights do not match"):
        train.run(demos, tmp_path / "bad.pt", {"steps": 1, "batch": 4}, cfg, progress=False, init=bad)


def test_train_cli_init_errors_are_clear(tmp_path, capsys):
    from t2f_lite.commands.main import main

    missing = str(tmp_path / "missing.pt")
    assert main(["train", "--init", missing, "--steps", "1"]) == 2
    err = capsys.readouterr().err
    assert f"--init {missing}: no such file" in err and "benchmark, full" in err
    (tmp_path / "damaged.pt").write_bytes(b"not a checkpoint")
    assert main(["train", "--init", str(tmp_path / "damaged.pt"), "--steps", "1"]) == 2
    assert "is damaged or not a t2f_lite checkpoint" in capsys.readouterr().err
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    assert main(["train", "--init", str(tmp_path / "other.pt"), "--steps", "1"]) == 2
    assert "neither a SigLIP-lite backbone" in capsys.readouterr().err


def test_fine_tuning_takes_the_command_lines_options_and_prints_the_changes(tmp_path, demos, capsys):
    """`train --init CK`: the options that change no parameter's shape (train.TUNE_KEYS) are this
    run's (their defaults are DEFAULT_CONFIG's, the shipped configuration), CK's architecture is kept,
    and the options that differ from CK's are printed; the meta records the init file."""
    a = train_command.parser().parse_args([])
    assert (a.steps, a.init, a.device, a.lr, a.seed) == (1300, None, "cpu", 2e-3, 0)
    assert (a.steps, a.lr, a.seed) == tuple(train.TRAIN_DEFAULTS[k] for k in ("steps", "lr", "seed"))
    cfg = {**TINY, "prior": 0.0, "mirror_detail": False}
    train.run(demos, tmp_path / "base.pt", {"steps": 1, "batch": 4, "grounding_parts": 0}, cfg, progress=False)
    ck = torch.load(tmp_path / "base.pt", weights_only=True)
    run_cfg = {k: v for k, v in M.DEFAULT_CONFIG.items() if k != "encoder"}
    meta = {}
    new, backbone, init = train_command.start_from(str(tmp_path / "base.pt"), dict(run_cfg), meta)
    assert (new["prior"], new["mirror_detail"]) == (4.0, True)
    assert new["encoder"] == ck["config"]["encoder"] and backbone is None
    assert init.keys() == ck["state_dict"].keys() and all(torch.equal(init[k], ck["state_dict"][k]) for k in init)
    out = capsys.readouterr().out
    assert "changed options: prior 0.0 -> 4.0, mirror_detail False -> True" in out
    assert meta["init"]["path"] == str(tmp_path / "base.pt") and len(meta["init"]["md5"]) == 32
    same, _, _ = train_command.start_from(str(tmp_path / "base.pt"), {**run_cfg, "prior": 0.0,
                                                                       "mirror_detail": False}, {})
    assert "changed options" not in capsys.readouterr().out and same["prior"] == 0.0
    kept = train.init_config(ck, {"prior": 0.0, "mirror_detail": False})
    assert (kept["prior"], kept["mirror_detail"]) == (0.0, False)


def test_start_without_init_is_the_shipped_frozen_encoder():
    """No --init: the encoder config and weights of model.frozen_backbone(), fresh adapters on it."""
    meta = {}
    cfg, backbone, init = train_command.start_from(None, {"prior": 4.0}, meta)
    enc_cfg, want = M.frozen_backbone()
    assert init is None and cfg["encoder"] == enc_cfg and cfg["prior"] == 4.0
    assert backbone.keys() == want.keys() and all(torch.equal(backbone[k], want[k]) for k in want)
    assert "frozen" in meta["backbone"]


def test_mirror_detail_option_roundtrip(tmp_path):
    m = M.build_model({**TINY, "mirror_detail": True})
    assert m.detail.mirror and all(b.mirror for b in m.detail.context)
    M.save_model(m, tmp_path / "m.pt")
    assert M.load_model(tmp_path / "m.pt").detail.mirror
    off = M.build_model({**TINY, "mirror_detail": False})
    assert not off.detail.mirror and not any(b.mirror for b in off.detail.context)
    M.save_model(off, tmp_path / "off.pt")
    assert not M.load_model(tmp_path / "off.pt").detail.mirror
    # fine-tuning may switch it on (no parameter changes shape)
    ck = torch.load(tmp_path / "off.pt", weights_only=True)
    assert train.init_config(ck, {"mirror_detail": True})["mirror_detail"] is True


def test_concat_demos_joins_folders(demos):
    """demos.concat_demos (`train --data A B`) of in-memory records: arrays and lists joined in order;
    one part is returned as it is."""
    both = concat_demos([demos, demos])
    n = len(demos["rgb"])
    assert len(both["rgb"]) == 2 * n == len(both["instruction"]) and set(both) == set(demos)
    assert np.array_equal(both["pick"][n:], demos["pick"]) and np.array_equal(both["rgb"][n:], demos["rgb"])
    assert np.array_equal(both["keypoints"][:n], demos["keypoints"])
    assert both["instruction"] == demos["instruction"] * 2
    assert concat_demos([demos]) is demos
    with pytest.raises(ValueError, match="at least one"):
        concat_demos([])


def test_training_options_are_checked_before_any_work(tmp_path, demos, capsys):
    """train.run / pretrain.run / the CLIs: a wrong number names the option and what is allowed."""
    from t2f_lite.commands.main import main
    from t2f_lite.training import pretrain

    for kwargs, match in (({"steps": 0}, "steps must be an integer >= 1"),
                          ({"steps": 1, "batch": 0}, "batch must be"),
                          ({"steps": 1, "save_every": 0}, "save-every must be"),
                          ({"steps": 1, "lr": float("nan")}, "lr must be"),
                          ({"steps": 1, "seed": -2}, "seed must be"),
                          ({"steps": None}, "steps must be an integer >= 1")):    # a step budget only
        with pytest.raises(ValueError, match=match):
            train.run(demos, tmp_path / "m.pt", kwargs, TINY, progress=False)
        if kwargs["steps"] is not None:
            with pytest.raises(ValueError, match=match):
                pretrain.run(demos, tmp_path / "s.pt", progress=False, **kwargs)
    with pytest.raises(ValueError, match="threads must be"):
        pretrain.run(demos, tmp_path / "s.pt", progress=False, steps=1, threads=0)
    for bad, match in (({"bogus": 1}, "unknown training settings bogus; allowed: steps, batch"),
                       ({"kind": "product"}, "kind must be one of benchmark, full"),
                       ({"device": "tpu"}, "device must be one of auto, cpu, cuda")):
        with pytest.raises(ValueError, match=match):
            train.run(demos, tmp_path / "m.pt", bad, TINY, progress=False)
    assert not (tmp_path / "m.pt").exists() and not (tmp_path / "s.pt").exists()
    assert main(["train", "--out", str(tmp_path), "--steps", "1"]) == 2
    assert "is a folder" in capsys.readouterr().out
    assert main(["ablate", "--cells", "bogus"]) == 2
    assert "allowed: dora none lora ia3 full transformer softmax random" in capsys.readouterr().err
    assert main(["ablate", "--cells", "dora", "--episodes", "3"]) == 2
    assert "--episodes must be >= 10" in capsys.readouterr().err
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
        "fast": False, "checkpoint": "benchmark", "n": 5, "seed": 2, "split": "test"}
    with pytest.raises(ValueError, match="--n must be"):
        pixels.run(n=0)


@pytest.mark.parametrize("name", list(M.CHECKPOINTS))
def test_default_config_is_the_shipped_checkpoints_config(name):
    """DEFAULT_CONFIG (what `train` with no option builds) is each shipped checkpoint's config, key
    for key (the vocabulary aside, which travels with the checkpoint)."""
    ck = torch.load(M.CHECKPOINTS[name], weights_only=True)
    config = {k: v for k, v in ck["config"].items() if k != "vocab"}
    assert config == M.DEFAULT_CONFIG
    assert (M.DEFAULT_CONFIG["prior"], M.DEFAULT_CONFIG["context"]) == (4.0, 5)
    assert M.DEFAULT_CONFIG["mirror_detail"] is True
    # the architecture only: no training setting (loss weights, relabelling) in a checkpoint's config
    assert not {"gate", "occluders", "augment", "grounding", "grounding_loss", "grounding_parts",
                "relabel"} & set(ck["config"])
    assert ck["meta"]["train_config"]["grounding_parts"] == train.TRAIN_DEFAULTS["grounding_parts"]
    assert M.build_model().config["encoder"] == ck["config"]["encoder"]


def test_shipped_checkpoints_predict_as_recorded():
    """Both shipped checkpoints give the predictions recorded in tests/data/shipped_predictions.json
    (one torch thread; six training observations of seed 7): the pick / place pixels and, per
    heatmap, its sum, its peak and 64 values on an 8 x 8 grid of pixels.

    On one machine a re-saved checkpoint predicts bit for bit as before (checked when the
    checkpoints were re-saved with architecture-only configs). Across CPUs the float kernels round
    differently, and a refined peak between two near-equal pixels can move by half a pixel (0.55 px
    measured between two machines of this project), so the record is held to 1 px and the heatmaps
    to 1e-3: a change of the model's code or weights moves them far more."""
    import json

    want = json.loads((Path(__file__).parent / "data" / "shipped_predictions.json").read_text())
    grid = np.linspace(8, 215, 8).astype(int)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        recs = make_shard("train", 7, 0, 6)
        got = {name: [M.predict(M.load_model(name), r["rgb"], r["depth"], r["instruction"]) for r in recs]
               for name in ("benchmark", "full")}
    finally:
        torch.set_num_threads(threads)
    assert set(want) == {"benchmark", "full"} and all(len(want[k]) == 6 for k in want)
    for name in want:
        for r, g, w in zip(recs, got[name], want[name]):
            assert r["instruction"] == w["instruction"]
            assert np.abs(np.subtract(g["pick"], w["pick"])).max() < 1.0, (name, w["instruction"])
            assert np.abs(np.subtract(g["place"], w["place"])).max() < 1.0, (name, w["instruction"])
            for key in ("heat_pick", "heat_place"):
                h = g[key].astype(np.float64)
                assert h.sum() == pytest.approx(w[key]["sum"], rel=1e-3), (name, key)
                assert h.max() == pytest.approx(w[key]["max"], abs=1e-3), (name, key)
                assert np.abs(h[np.ix_(grid, grid)].ravel() - w[key]["samples"]).max() < 1e-3, (name, key)
    assert want["benchmark"] != want["full"]                # two different models


def test_load_model_refuses_incomplete_or_unknown_configs(tmp_path):
    """A checkpoint's config must have every DEFAULT_CONFIG key and no other (vocab aside): a clear
    ValueError names the key and lists what is allowed."""
    M.save_model(M.build_model(TINY), tmp_path / "m.pt")
    ck = torch.load(tmp_path / "m.pt", weights_only=True)
    assert M.load_model(tmp_path / "m.pt").config == ck["config"]
    for key in ("prior", "mirror_detail", "encoder"):
        broken = {**ck, "config": {k: v for k, v in ck["config"].items() if k != key}}
        torch.save(broken, tmp_path / "missing.pt")
        with pytest.raises(ValueError, match=rf"incomplete config: no {key} \(a checkpoint needs the "
                                             r"architecture, every key of DEFAULT_CONFIG: encoder, peft"):
            M.load_model(tmp_path / "missing.pt")
    for key in ("gate", "grounding_parts", "relabel", "bogus"):
        torch.save({**ck, "config": {**ck["config"], key: 0.0}}, tmp_path / "unknown.pt")
        with pytest.raises(ValueError, match=rf"config keys that are not architecture: {key} \(allowed: encoder, "
                                             r".*, vocab; training settings"):
            M.load_model(tmp_path / "unknown.pt")
    no_vocab = {**ck, "config": {k: v for k, v in ck["config"].items() if k != "vocab"}}
    torch.save(no_vocab, tmp_path / "novocab.pt")
    assert M.load_model(tmp_path / "novocab.pt").vocab == M.load_model(tmp_path / "m.pt").vocab


def test_frozen_backbone_is_the_checkpoints_encoder_without_adapters():
    """model.frozen_backbone: a SigLIP-lite state dict that loads (strictly) into a fresh SigLIPLite
    and holds the checkpoint's base weights (the DoRA layers' frozen base); the same for the
    benchmark and the full checkpoint (the full one was fine-tuned with the encoder frozen)."""
    from t2f_lite.perception.encoder import EncoderConfig, SigLIPLite

    assert M.DEFAULT_BACKBONE == "benchmark"
    backbones = {}
    for name in M.CHECKPOINTS:
        cfg, sd = M.frozen_backbone(name)
        state = torch.load(M.CHECKPOINTS[name], weights_only=True)["state_dict"]
        assert cfg == M.DEFAULT_CONFIG["encoder"]
        enc = SigLIPLite(EncoderConfig(**cfg))
        enc.load_state_dict(sd)                                       # strict: every key, no other
        assert not any(s in k for k in sd for s in ("lora_", "magnitude", "ia3"))
        for k, v in sd.items():
            head, _, leaf = k.rpartition(".")
            src = [c for c in (f"encoder.{k}", f"encoder.{head}.base.{leaf}") if c in state]
            assert len(src) == 1, k
            assert torch.equal(v, state[src[0]]), k
        n_base = sum(1 for k in sd if f"encoder.{k.rpartition('.')[0]}.base.{k.rpartition('.')[2]}" in state)
        assert n_base == 4 * (cfg["vision_layers"] + cfg["text_layers"])   # q and v: weight and bias
        backbones[name] = sd
    a, b = backbones["benchmark"], backbones["full"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert M.frozen_backbone()[1].keys() == a.keys()


def test_resolve_device_and_the_device_option(capsys):
    """options.resolve_device: cpu, auto (cpu without CUDA), cuda only with a CUDA device, any other
    name refused; `train --device cuda` without one exits 2 with the message, before any work."""
    from t2f_lite.commands.main import main
    from t2f_lite.training.options import DEVICES, resolve_device

    assert DEVICES == ("auto", "cpu", "cuda")
    assert resolve_device("cpu") == torch.device("cpu") and resolve_device() == torch.device("cpu")
    with pytest.raises(ValueError, match="device must be one of auto, cpu, cuda, got 'gpu'"):
        resolve_device("gpu")
    with pytest.raises(ValueError, match="device must be one of"):
        resolve_device("cuda:0")
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA: the cpu-only branch cannot be checked here")
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ValueError, match=r"--device cuda: this torch sees no CUDA device .*use --device cpu or auto"):
        resolve_device("cuda")
    assert main(["train", "--device", "cuda", "--steps", "1", "--data", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert "error: --device cuda: this torch sees no CUDA device" in err
    assert main(["train", "--device", "gpu"]) == 2                     # argparse's choices
    assert "invalid choice: 'gpu'" in capsys.readouterr().err
