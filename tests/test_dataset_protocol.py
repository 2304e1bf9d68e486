"""Demonstrations on disk (section III-E) and the evaluation protocol (section IV-B)."""
import json

import numpy as np
import pytest

from t2f_lite.data import language as L
from t2f_lite.data.dataset import (
    N_KEYPOINTS,
    TEST_SEED_BASE,
    gaussian_heatmap,
    generate,
    load_index,
    load_shard,
    make_shard,
)
from t2f_lite.data.protocol import evaluate, oracle_policy, random_policy, stateful
from t2f_lite.data.tasks import TASKS, unseen_combinations
from t2f_lite.sim.camera import unproject
from t2f_lite.training import captions
from t2f_lite.training.demos import PackedRows, concat_demos, demos_from_records, load_demos


def test_gaussian_heatmap():
    h = gaussian_heatmap((100.0, 50.0))
    assert h.shape == (224, 224) and h.dtype == np.float32
    assert h.max() == pytest.approx(1.0) and np.unravel_index(h.argmax(), h.shape) == (50, 100)
    assert h[50, 105] == pytest.approx(np.exp(-0.5), rel=1e-5)  # sigma 5 px at 224
    assert gaussian_heatmap((56.0, 56.0), size=112)[56, 58] == pytest.approx(np.exp(-0.5 * (2 / 2.5) ** 2), rel=1e-5)
    with pytest.raises(ValueError):
        gaussian_heatmap((np.nan, 1.0))
    many = gaussian_heatmap(np.array([[100.0, 50.0], [3.0, 4.0]]))          # (B, 2) -> (B, H, W)
    assert many.shape == (2, 224, 224) and np.array_equal(many[0], h)
    with pytest.raises(ValueError, match=r"\(2,\) or \(B, 2\)"):
        gaussian_heatmap(np.zeros((2, 3)))


def test_generate_and_load(tmp_path):
    generate(tmp_path, 70, seed=1, workers=1, progress=False)
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["n"] == 70 and len(index["shards"]) == 2
    assert not list(tmp_path.glob(".*"))  # no temporary files left
    ds = load_demos(tmp_path)                           # what training reads (demos.load_folders)
    assert ds["rgb"][69].shape == (224, 224, 3) and len(ds["rgb"]) == 70
    # pixels are consistent with K and the pose: unprojecting with the depth lands on the cloth
    u, v = np.round(ds["pick"][69]).astype(int)
    assert ds["depth"][69][v, u] < 1.0
    # same seed, same data
    other = tmp_path / "again"
    generate(other, 70, seed=1, workers=2, progress=False)
    again = load_demos(other)
    assert np.array_equal(again["rgb"][33], ds["rgb"][33]) and load_index(other)["demos"] == index["demos"]
    # demos.load_demos: the same records in memory, cut at max_n across a shard boundary
    mem = load_demos(tmp_path, max_n=66)
    assert mem["rgb"].shape == (66, 224, 224, 3) and mem["depth"].dtype == np.float32
    assert isinstance(mem["rgb"], PackedRows) and isinstance(mem["pick"], np.ndarray)
    assert len(mem["instruction"]) == len(mem["keypoints"]) == 66
    first = load_shard(tmp_path, "shard_00000.npz")
    for i in (0, 63, 64, 65):
        assert np.array_equal(mem["rgb"][i], ds["rgb"][i]) and np.allclose(mem["pick"][i], ds["pick"][i])
        assert mem["instruction"][i] == index["demos"][i]["instruction"]
    assert np.array_equal(first["rgb"][63], mem["rgb"][63])
    mem_all = ds
    assert len(mem_all["rgb"]) == 70 and mem_all["keypoints"].shape[1:] == (N_KEYPOINTS, 2)
    # keypoint pixels: every named keypoint of the garment, the pick part's one is the pick pixel
    from t2f_lite.sim.garments import keypoint_names

    for i in (0, 40, 69):
        meta = index["demos"][i]
        names = keypoint_names(meta["garment"])
        assert np.allclose(mem_all["keypoints"][i, names.index(meta["pick_part"])], mem_all["pick"][i])
        assert np.all(np.isfinite(mem_all["keypoints"][i, :len(names)]))
    # a folder made before the keypoints were stored is refused (the part losses need them)
    import zipfile

    old = tmp_path / "old"
    old.mkdir()
    (old / "index.json").write_text((tmp_path / "index.json").read_text())
    for s in index["shards"]:
        with np.load(tmp_path / s["file"]) as z:
            np.savez(old / s["file"], **{k: z[k] for k in ("rgb", "depth", "pick", "place")})
    assert "keypoints" not in load_shard(old, "shard_00000.npz") and zipfile.is_zipfile(old / "shard_00000.npz")
    with pytest.raises(ValueError, match="shard_00000.npz has no keypoint pixels; regenerate the folder with "
                                         "`python -m t2f_lite dataset`"):
        load_demos(old)


def test_damaged_shard_is_named(tmp_path):
    generate(tmp_path, 5, seed=0, workers=1, progress=False)
    shard = tmp_path / "shard_00000.npz"
    shard.write_bytes(shard.read_bytes()[:500])
    with pytest.raises(ValueError, match="damaged shard .*shard_00000.npz"):
        load_demos(tmp_path)
    (tmp_path / "index.json").write_text("{not json")
    with pytest.raises(ValueError, match="damaged index"):
        load_demos(tmp_path)
    with pytest.raises(FileNotFoundError, match="python -m t2f_lite dataset"):
        load_demos(tmp_path / "nothing")


def test_training_demos_hold_no_unseen_combination_or_wording():
    held_out = unseen_combinations()
    demos = make_shard("train", 0, 0, 120) + make_shard("train", 0, 1, 60, noise_m=0.012)
    unseen_words = set(L.words(" ".join(L.UNSEEN_TEMPLATES))) - set(L.seen_lexicon())
    for d in demos:
        assert (d["garment"], d["sub"].pick, d["sub"].place) not in held_out
        assert not set(L.words(d["instruction"])) & unseen_words
    assert {d["task"] for d in demos} == set(TASKS)


def test_execution_noise_perturbs_states_not_labels(tmp_path):
    """dataset.episode(noise_m): the expert executes a noisy action, each record keeps the clean
    expert action on the state it sees (DART); step 1 starts from the same garment; deterministic;
    train only; recorded in the index."""
    from t2f_lite.data.dataset import episode, surface_pixel
    from t2f_lite.data.tasks import oracle_action

    steps = TASKS["TSF"].steps
    clean = episode("tshirt", steps, 3)
    noisy = episode("tshirt", steps, 3, noise_m=0.012)
    again = episode("tshirt", steps, 3, noise_m=0.012)
    assert np.array_equal(clean[0]["rgb"], noisy[0]["rgb"])            # same first state
    assert not np.array_equal(clean[1]["rgb"], noisy[1]["rgb"])        # perturbed later states
    assert all(np.array_equal(a["rgb"], b["rgb"]) and np.array_equal(a["pick"], b["pick"])
               for a, b in zip(noisy, again))
    # the label of a later step is the expert's action on the perturbed state: replay the noise
    from t2f_lite.sim.camera import project
    from t2f_lite.sim.cloth import make_garment, pick_place
    cloth = make_garment("tshirt", 3)
    rng = np.random.default_rng([3, 13])
    for i, sub in enumerate(steps):
        pick, place = oracle_action(cloth, sub)
        h = cloth.height[cloth.keypoints[sub.pick]]
        assert np.allclose(project(np.array([[pick[0], pick[1], h]]), 224)[0][0], noisy[i]["pick"], atol=1e-4)
        assert np.allclose(surface_pixel(place, noisy[i]["depth"]), noisy[i]["place"], atol=1e-4)
        pick_place(cloth, pick + rng.normal(0, 0.012, 2), place + rng.normal(0, 0.012, 2))
    with pytest.raises(ValueError, match="training demonstrations only"):
        make_shard("UT", 0, 0, 2, noise_m=0.01)
    with pytest.raises(ValueError, match=">= 0"):
        episode("tshirt", steps, 3, noise_m=-1.0)
    out = generate(tmp_path / "n", 3, seed=1, workers=1, progress=False, noise_mm=12)
    assert json.loads((out / "index.json").read_text())["noise_mm"] == 12.0


def test_test_conditions():
    ut = make_shard("UT", 0, 0, 10)
    assert all(d["sub"].unseen for d in ut)
    ui = make_shard("UI", 0, 0, 10)
    assert all(not d["sub"].unseen for d in ui)
    for d in ui:
        assert any(d["instruction"].startswith(t.split("{")[0]) for t in L.UNSEEN_TEMPLATES)
    train_seeds = {d["seed"] for d in make_shard("train", 0, 0, 30)}
    assert max(train_seeds) < min(d["seed"] for d in ui)


def test_demo_pixels_unproject_to_the_expert_points():
    d = make_shard("SI", 2, 0, 1)[0]
    size = d["depth"].shape[0]
    for key in ("pick", "place"):
        u, v = np.round(d[key]).astype(int)
        p = unproject(d[key][None], np.array([d["depth"][v, u]]), size)[0]
        assert abs(p[2]) < 0.03  # on the table or the cloth


def test_protocol_oracle_is_perfect_and_random_is_the_floor():
    oracle = evaluate(stateful(oracle_policy), episodes=2, tasks=("DTF", "TF"))
    for c in ("SI", "UI", "UT"):
        assert oracle[c]["avg"]["sr"] == 100.0 and oracle[c]["avg"]["episode_sr"] == 100.0
        assert oracle[c]["DTF"]["mpd"] < 1e-3
    rand = evaluate(random_policy(0), episodes=2, tasks=("DTF", "TF"))
    assert rand["SI"]["avg"]["sr"] < 15.0


def test_noisy_oracle_loses_steps_as_its_noise_grows_and_repeats_by_seed():
    """noisy_oracle_policy: sigma 0 is the expert; a few pixels of noise cost steps (a 1.25 cm test
    forgives about 3 px at 4 mm per px); the same seed gives the same table; a bad sigma is refused."""
    from t2f_lite.data.protocol import noisy_oracle_policy
    zero = evaluate(noisy_oracle_policy(0.0), episodes=2, conditions=("SI",), tasks=("DTF",))
    assert zero["SI"]["avg"]["sr"] == 100.0
    loud = evaluate(noisy_oracle_policy(8.0, seed=3), episodes=2, conditions=("SI",), tasks=("DTF",))
    assert loud["SI"]["avg"]["sr"] < 100.0 and loud["SI"]["avg"]["mpd"] > zero["SI"]["avg"]["mpd"]
    assert evaluate(noisy_oracle_policy(8.0, seed=3), episodes=2, conditions=("SI",), tasks=("DTF",)) == loud
    with pytest.raises(ValueError, match="pixels >= 0"):
        noisy_oracle_policy(-1.0)
    from t2f_lite.commands.evaluate import make_policy
    with pytest.raises(ValueError, match="oracle policy only"):
        make_policy("random", noise_px=1.0)


def test_protocol_counts_only_policy_steps():
    calls = []

    def policy(rgb, depth, instruction):
        calls.append(instruction)
        return (0.0, 0.0), (0.0, 0.0)

    evaluate(policy, episodes=1, conditions=("UT",), tasks=("FCIF",))
    assert len(calls) == 1 and ("bottom right" in calls[0] or "lower right" in calls[0])
    calls.clear()
    evaluate(policy, episodes=1, conditions=("SI",), tasks=("FCIF",))
    assert len(calls) == 3


def test_protocol_bad_policy_output():
    with pytest.raises(ValueError, match="finite"):
        evaluate(lambda r, d, i: ((np.nan, 0.0), (0.0, 0.0)), episodes=1, tasks=("DSF",))
    with pytest.raises(ValueError, match="condition"):
        evaluate(random_policy(), conditions=("XX",))


def test_training_and_pretraining_refuse_test_splits(tmp_path):
    """A test folder passed as --data (SI / UI / UT demonstrations) is refused before any step."""
    from t2f_lite.data.dataset import check_train_split
    from t2f_lite.training import pretrain, train

    check_train_split({"rgb": np.zeros((2, 8, 8, 3), np.uint8), "condition": ["train", "train"]})
    with pytest.raises(ValueError, match="at least one demonstration"):
        check_train_split({"rgb": np.zeros((0, 8, 8, 3), np.uint8), "condition": []})
    for cond in ("SI", "UI", "UT"):
        demos = demos_from_records(make_shard(cond, 0, 0, 2, size=64))
        with pytest.raises(ValueError, match=f"train split only.*{cond}"):
            train.run(demos, tmp_path / "m.pt", {"steps": 1}, progress=False)
        with pytest.raises(ValueError, match=f"train split only.*{cond}"):
            pretrain.run(demos, tmp_path / "s.pt", steps=1, progress=False, threads=1)
    with pytest.raises(ValueError, match="needs the demonstrations' split"):
        check_train_split({"rgb": np.zeros((1, 8, 8, 3), np.uint8)})
    assert not (tmp_path / "m.pt").exists() and not (tmp_path / "s.pt").exists()


def test_full_and_open_splits_are_the_full_checkpoints_only(tmp_path):
    """The full split stores every step of the tasks' plans (the unseen-task combinations too), the
    open split open plans that fold; both train the full checkpoint only, never the benchmark one."""
    from t2f_lite.data.dataset import check_train_split
    from t2f_lite.training import train

    full = make_shard("full", 0, 0, 40, size=64)
    combos = {(r["garment"], r["sub"].pick, r["sub"].place) for r in full}
    assert combos & unseen_combinations() and all(r["condition"] == "full" for r in full)
    assert all(r["seed"] < TEST_SEED_BASE for r in full)
    opened = make_shard("open", 0, 0, 24, size=64)
    assert {r["garment"] for r in opened} == {"towel", "tshirt", "trousers"}
    assert all(r["task"] == "open" and r["sub"].pick != r["sub"].place for r in opened)
    tiny = {"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                            mlp_ratio=2.0, embed_dim=8, max_len=32), "d_h": 4, "channels": 4}
    for recs in (full, opened):
        demos = demos_from_records(recs)
        with pytest.raises(ValueError, match="the train split only.*unseen-task combinations.*train --full"):
            train.run(demos, tmp_path / "m.pt", {"steps": 1}, tiny, progress=False)
        check_train_split(demos, "training", ("train", "full", "open"))
    model = train.run(demos_from_records(full + opened), tmp_path / "f.pt", {"steps": 1, "batch": 4, "kind": "full"},
                      tiny, progress=False)
    assert model.meta["kind"] == "full"
    with pytest.raises(ValueError, match="kind must be one of"):
        train.run(demos_from_records(full), tmp_path / "g.pt", {"steps": 1, "kind": "product"}, tiny, progress=False)


def test_open_plans_fold_and_are_deterministic():
    """Every step of an open plan grasps a part in sight (no fold covers it) and folds."""
    from t2f_lite.data.tasks import MAX_OPEN_STEPS, Task, open_plan, run_oracle
    from t2f_lite.sim.cloth import is_covered
    from t2f_lite.sim.garments import keypoint_names

    for garment in ("towel", "tshirt", "trousers"):
        for seed in range(3):
            plan = open_plan(garment, seed, np.random.default_rng([seed, 5]))
            assert plan == open_plan(garment, seed, np.random.default_rng([seed, 5]))
            assert 1 <= len(plan) <= MAX_OPEN_STEPS
            assert all(s.pick in keypoint_names(garment) and s.place in keypoint_names(garment) for s in plan)
            states = run_oracle(Task("open", garment, "an open plan", plan), seed=seed)
            assert [h["mode"] for h in states[-1].history] == ["fold"] * len(plan)
            assert not any(is_covered(state, state.keypoints[sub.pick]) for state, sub in zip(states, plan))
    with pytest.raises(ValueError, match="unknown garment"):
        open_plan("jacket", 0, np.random.default_rng(0))


def test_paper_count_adds_the_expert_steps_and_the_open_split():
    """sr_paper counts every step, the expert's too (Deng et al. / BiFold); sr only the policy's. A
    policy that always misses: under UT (FCIF: the policy does 1 of 4 steps) its sr is 0 but the
    expert's first two steps, made before the miss, are free successes; the open split has one row
    per garment, every step by the policy, so there sr_paper = sr."""
    def miss(rgb, depth, instruction):
        return (0.0, 0.0), (0.0, 0.0)

    t = evaluate(miss, episodes=2, conditions=("UT", "open"), tasks=("FCIF",))
    assert t["UT"]["FCIF"]["sr"] == 0.0 and t["UT"]["FCIF"]["sr_paper"] == 50.0
    assert set(t["open"]) == {"towel", "tshirt", "trousers", "avg"}
    assert all(t["open"][g]["sr_paper"] == t["open"][g]["sr"] for g in t["open"])
    oracle = evaluate(stateful(oracle_policy), episodes=2, conditions=("open",))
    assert oracle["open"]["avg"]["sr"] == 100.0 and oracle["open"]["avg"]["episode_sr"] == 100.0
    assert evaluate(stateful(oracle_policy), episodes=2, conditions=("open",)) == oracle   # deterministic


def test_text_the_model_trains_on_holds_no_unseen_phrase():
    """Phrase by phrase (not word by word): the instructions step.make_batch re-draws for training
    demonstrations (clean and DART) and the part captions of the grounding losses and pretraining
    contain no unseen part or garment phrasing and no unseen template's verb phrase, and each
    instruction parses back to a pick/place pair that is not an unseen task."""
    from t2f_lite.training import step

    def phrase_in(phrase, text):
        a, b = L.words(phrase), L.words(text)
        return any(b[i:i + len(a)] == a for i in range(len(b) - len(a) + 1))

    unseen = [p for v in L.PARTS.values() for p in v["unseen"]]
    unseen += [g for v in L.GARMENT_WORDS.values() for g in v["unseen"]]
    for t in L.UNSEEN_TEMPLATES:        # "Seize the", "and drop it over the", ...
        unseen += [f.strip() for f in t.replace("{garment}'s", "{garment}").split("{")
                   for f in [f.split("}")[-1]] if f.strip() not in ("", "of the")]
    assert "and drop it over the" in unseen and "sleeve on the left" in unseen
    held_out = unseen_combinations()
    demos = demos_from_records(make_shard("train", 0, 0, 60, size=64)
                                     + make_shard("train", 0, 1, 30, size=64, noise_m=0.012))
    rng = np.random.default_rng(0)
    for _ in range(20):
        idx = np.arange(len(demos["rgb"]))
        for i, text in zip(idx, step.batch_instructions(demos, idx, rng)):
            assert not any(phrase_in(p, text) for p in unseen), text
            pick, place = L.parse_instruction(text, demos["garment"][i])
            assert (pick, place) == (demos["pick_part"][i], demos["place_part"][i])
            assert (demos["garment"][i], pick, place) not in held_out
    for garment in ("towel", "tshirt", "trousers"):
        from t2f_lite.sim.garments import keypoint_names

        for part in keypoint_names(garment):
            for _ in range(10):
                cap = captions.part_caption(part, captions.garment_noun(garment, rng), rng)
                assert not any(phrase_in(p, cap) for p in unseen) and " and " not in f" {cap} ", cap


def test_bad_numbers_for_heatmaps_datasets_and_evaluation(tmp_path, capsys):
    from t2f_lite.commands.main import main
    from t2f_lite.data.protocol import evaluate, random_policy

    for sigma in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="sigma must be a finite number of pixels > 0"):
            gaussian_heatmap((10.0, 10.0), 32, sigma)
    with pytest.raises(ValueError, match="size must be an integer >= 1"):
        gaussian_heatmap((1.0, 1.0), 0)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        generate(tmp_path / "d", 2, seed=-1, progress=False)
    assert not (tmp_path / "d").exists()
    with pytest.raises(ValueError, match="at least one task"):
        evaluate(random_policy(0), 1, tasks=())
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        evaluate(random_policy(0), 1, seed=-1, tasks=("DSF",))
    (tmp_path / "file.txt").write_text("x")
    out = str(tmp_path / "file.txt")
    assert main(["fold", "--garment", "towel", "--fold", "triangle", "--out", out]) == 2
    assert "cannot read or write" in capsys.readouterr().err


def test_evaluation_is_deterministic():
    """The same policy and seed give the same table (episodes, wordings and garments are seeded)."""
    from t2f_lite.data.protocol import evaluate, random_policy

    a = evaluate(random_policy(3), 2, seed=1, conditions=("SI", "UT"), tasks=("DTF", "TF"))
    b = evaluate(random_policy(3), 2, seed=1, conditions=("SI", "UT"), tasks=("DTF", "TF"))
    assert a == b
    assert a != evaluate(random_policy(3), 2, seed=2, conditions=("SI", "UT"), tasks=("DTF", "TF"))


def test_packed_rows_index_as_the_array_they_pack():
    """demos.PackedRows: rows[int] (negative too), rows[slice], rows[int array], len, shape, dtype
    and np.asarray give what the packed array gives; other keys are an IndexError."""
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (7, 5, 4, 3), dtype=np.uint8)
    depth = rng.uniform(0.9, 1.0, (7, 5, 4)).astype(np.float32)
    for a in (rgb, depth):
        rows = PackedRows.pack(a)
        assert len(rows) == 7 and rows.shape == a.shape and rows.dtype == a.dtype and rows.row_shape == a.shape[1:]
        for i in (0, 3, 6, -1, -7, np.int64(2)):
            assert np.array_equal(rows[i], a[i]) and rows[i].dtype == a.dtype
        for sl in (slice(None), slice(2, 5), slice(None, None, 2), slice(-3, None), slice(5, 2), slice(1, 100)):
            assert np.array_equal(rows[sl], a[sl]) and rows[sl].shape == a[sl].shape
        for idx in (np.array([4, 0, 4, 6]), np.array([-1, 1]), np.arange(7)[::-1], np.array([], int), [2, 3]):
            assert np.array_equal(rows[idx], a[idx]) and rows[idx].shape == a[idx].shape
        assert np.array_equal(np.asarray(rows), a) and np.asarray(rows, np.float64).dtype == np.float64
        assert rows.nbytes_packed > 0
        for bad in (np.array([0.5, 1.0]), np.zeros((2, 2), int)):
            with pytest.raises(IndexError, match="PackedRows takes an int, a slice or a 1-D integer array"):
                rows[bad]
        with pytest.raises(IndexError):
            rows[7]
    flat = np.zeros((3, 64, 64, 3), np.uint8)
    assert PackedRows.pack(flat).nbytes_packed < flat.nbytes // 20      # flat images pack small


def test_load_demos_packs_folders_and_concat_joins_them_without_copying(tmp_path):
    """load_demos of a generated folder: images as PackedRows equal to the shards, max_n keeps the
    first rows; concat_demos of two folders shares their packed rows (no image copied) and joins
    the arrays and lists in order."""
    a_dir = generate(tmp_path / "a", 5, seed=3, size=64, workers=1, progress=False)
    b_dir = generate(tmp_path / "b", 3, seed=4, size=64, workers=1, progress=False)
    shard = load_shard(a_dir, "shard_00000.npz")
    a, b = load_demos(a_dir), load_demos(b_dir)
    assert isinstance(a["rgb"], PackedRows) and isinstance(a["depth"], PackedRows)
    assert np.array_equal(np.asarray(a["rgb"]), shard["rgb"]) and np.array_equal(np.asarray(a["depth"]), shard["depth"])
    assert np.array_equal(a["pick"], shard["pick"])
    assert np.array_equal(a["keypoints"], shard["keypoints"], equal_nan=True)
    first = load_demos(a_dir, max_n=2)
    assert len(first["rgb"]) == len(first["pick"]) == len(first["instruction"]) == 2
    assert np.array_equal(first["rgb"][:], shard["rgb"][:2]) and first["instruction"] == a["instruction"][:2]
    assert len(load_demos(a_dir, max_n=99)["rgb"]) == 5
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="max-demos must be an integer >= 1"):
            load_demos(a_dir, bad)
    both = concat_demos([a, b])
    assert isinstance(both["rgb"], PackedRows) and len(both["rgb"]) == 8 and both["rgb"].shape == (8, 64, 64, 3)
    assert all(x is y for x, y in zip(both["rgb"].rows, a["rgb"].rows + b["rgb"].rows))     # shared, not copied
    assert all(x is y for x, y in zip(both["depth"].rows, a["depth"].rows + b["depth"].rows))
    assert np.array_equal(both["rgb"][5:], np.asarray(b["rgb"])) and np.array_equal(both["rgb"][[0, 7]][1], b["rgb"][2])
    assert np.array_equal(both["place"], np.concatenate([a["place"], b["place"]]))
    assert both["instruction"] == a["instruction"] + b["instruction"]
    assert both["condition"] == ["train"] * 8
    with pytest.raises(ValueError, match="rows differ in shape or dtype"):
        concat_demos([a, {**b, "rgb": PackedRows.pack(np.zeros((3, 32, 32, 3), np.uint8))}])


def test_wilson_interval_known_values():
    """protocol.wilson_interval: the Wilson score interval (percent) of k successes in n trials."""
    from t2f_lite.data.protocol import wilson_interval

    edge = 100 * 1.96 ** 2 / (10 + 1.96 ** 2)             # 0 of n: the upper end is z^2 / (n + z^2)
    assert edge == pytest.approx(27.754, abs=1e-3)
    assert wilson_interval(0, 10) == [0.0, pytest.approx(edge)]
    assert wilson_interval(10, 10) == [pytest.approx(100 - edge), 100.0]
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(23.659, abs=1e-3) and hi == pytest.approx(76.341, abs=1e-3)
    lo, hi = wilson_interval(50, 100)                     # narrower with more trials, same centre
    assert lo == pytest.approx(40.383, abs=1e-3) and hi == pytest.approx(59.617, abs=1e-3)
    # against the formula written out, at a fractional (effective) count
    k, n, z = 7.5, 12.5, 1.96
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert wilson_interval(k, n) == [pytest.approx(100 * (centre - half)), pytest.approx(100 * (centre + half))]
    assert all(np.isnan(wilson_interval(0, 0)))


def test_average_cell_means_sums_and_the_effective_count():
    """protocol.average_cell: figures averaged over the rows, n_steps and episodes summed, sr_ci the
    Wilson interval of the mean at n_eff = R^2 / sum(1 / n_i)."""
    from t2f_lite.data.protocol import average_cell, wilson_interval

    cells = [{"sr": 100.0 * k / n, "sr_ci": wilson_interval(k, n), "n_steps": n, "sr_first": f, "mpd": m,
              "miou": 50.0, "episode_sr": e, "sr_paper": 80.0, "episodes": 10}
             for k, n, f, m, e in ((9, 10, 100.0, 0.01, 90.0), (10, 40, 20.0, 0.03, 10.0))]
    avg = average_cell(cells)
    assert avg["sr"] == pytest.approx(0.5 * (90.0 + 25.0)) and avg["sr_first"] == 60.0
    assert avg["mpd"] == pytest.approx(0.02) and avg["episode_sr"] == 50.0 and avg["sr_paper"] == 80.0
    assert avg["n_steps"] == 50 and avg["episodes"] == 20
    n_eff = 4 / (1 / 10 + 1 / 40)                          # 32 steps' worth of evidence, not 50
    assert avg["sr_ci"] == pytest.approx(wilson_interval(avg["sr"] / 100 * n_eff, n_eff))
    same = average_cell([cells[0], cells[0]])              # two equal rows: one rate on 2 n steps
    assert same["sr_ci"] == pytest.approx(wilson_interval(18, 20))
    empty = dict(cells[0], n_steps=0)
    assert all(np.isnan(average_cell([cells[0], empty])["sr_ci"]))


def test_evaluate_cells_carry_intervals_step_counts_and_first_steps():
    """Every evaluate cell: sr inside its Wilson interval sr_ci, the policy's step count n_steps,
    sr_first (each episode's first policy step) and episodes; the markdown shows "sr [lo, hi]"."""
    from t2f_lite.data.protocol import average_cell, markdown, sr_text, wilson_interval

    table = evaluate(random_policy(1), episodes=2, conditions=("SI", "UT"), tasks=("DSF", "FCIF"))
    for c in table:
        rows = [r for r in table[c] if r != "avg"]
        for r in rows + ["avg"]:
            cell = table[c][r]
            lo, hi = cell["sr_ci"]
            assert 0.0 <= lo <= cell["sr"] <= hi <= 100.0, (c, r, cell)
            assert {"sr", "sr_ci", "n_steps", "sr_first", "mpd", "miou", "episode_sr", "sr_paper",
                    "episodes"} <= set(cell)
        for r in rows:
            cell = table[c][r]
            assert cell["episodes"] == 2 and cell["n_steps"] >= 2
            assert cell["sr_ci"] == wilson_interval(round(cell["sr"] * cell["n_steps"] / 100), cell["n_steps"])
            assert 0.0 <= cell["sr_first"] <= 100.0
        assert table[c]["avg"] == average_cell([table[c][r] for r in rows])
    # UT, FCIF: the expert makes three steps, the policy one per episode
    assert table["UT"]["FCIF"]["n_steps"] == 2 and table["UT"]["FCIF"]["sr_first"] == table["UT"]["FCIF"]["sr"]
    oracle = evaluate(stateful(oracle_policy), episodes=2, conditions=("SI",), tasks=("DSF",))["SI"]["DSF"]
    assert oracle["sr"] == oracle["sr_first"] == 100.0 and oracle["sr_ci"][1] == 100.0
    text = markdown(table)
    assert sr_text(table["SI"]["DSF"]) in text and sr_text(table["UT"]["avg"]) in text
    assert sr_text({"sr": 50.0, "sr_ci": wilson_interval(5, 10)}) == "50.0 [23.7, 76.3]"
