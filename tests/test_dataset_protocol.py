"""Demonstrations on disk (section III-E) and the evaluation protocol (section IV-B)."""
import json

import numpy as np
import pytest

from t2f_lite.data import language as L
from t2f_lite.data.dataset import (
    N_KEYPOINTS,
    TEST_SEED_BASE,
    DemoDataset,
    gaussian_heatmap,
    generate,
    load_shard,
    make_shard,
)
from t2f_lite.data.protocol import evaluate, oracle_policy, random_policy, stateful
from t2f_lite.data.tasks import TASKS, unseen_combinations
from t2f_lite.sim.camera import unproject
from t2f_lite.training import captions
from t2f_lite.training.demos import demos_from_records


def test_gaussian_heatmap():
    h = gaussian_heatmap((100.0, 50.0))
    assert h.shape == (224, 224) and h.dtype == np.float32
    assert h.max() == pytest.approx(1.0) and np.unravel_index(h.argmax(), h.shape) == (50, 100)
    assert h[50, 105] == pytest.approx(np.exp(-0.5), rel=1e-5)  # sigma 5 px at 224
    assert gaussian_heatmap((56.0, 56.0), size=112)[56, 58] == pytest.approx(np.exp(-0.5 * (2 / 2.5) ** 2), rel=1e-5)
    with pytest.raises(ValueError):
        gaussian_heatmap((np.nan, 1.0))


def test_generate_and_load(tmp_path):
    generate(tmp_path, 70, seed=1, workers=1, progress=False)
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["n"] == 70 and len(index["shards"]) == 2
    assert not list(tmp_path.glob(".*"))  # no temporary files left
    ds = DemoDataset(tmp_path)
    item = ds[69]
    assert item["rgb"].shape == (224, 224, 3) and item["heat_pick"].shape == (224, 224)
    # pixels are consistent with K and the pose: unprojecting with the depth lands on the cloth
    u, v = np.round(item["pick"]).astype(int)
    assert item["depth"][v, u] < 1.0
    # same seed, same data
    other = tmp_path / "again"
    generate(other, 70, seed=1, workers=2, progress=False)
    again = DemoDataset(other)
    assert np.array_equal(again[33]["rgb"], ds[33]["rgb"]) and again.demos == ds.demos
    # demos.load_demos: the same records in memory, cut at max_n across a shard boundary
    from t2f_lite.training.demos import load_demos

    mem = load_demos(tmp_path, max_n=66)
    assert mem["rgb"].shape == (66, 224, 224, 3) and mem["depth"].dtype == np.float32
    for i in (0, 63, 64, 65):
        assert np.array_equal(mem["rgb"][i], ds[i]["rgb"]) and np.allclose(mem["pick"][i], ds[i]["pick"])
        assert mem["instruction"][i] == ds.demos[i]["instruction"]
    mem_all = load_demos(tmp_path)
    assert len(mem_all["rgb"]) == 70 and mem_all["keypoints"].shape[1:] == (N_KEYPOINTS, 2)
    # keypoint pixels: every named keypoint of the garment, the pick part's one is the pick pixel
    from t2f_lite.sim.garments import keypoint_names

    for i in (0, 40, 69):
        meta = ds.demos[i]
        names = keypoint_names(meta["garment"])
        assert np.allclose(mem_all["keypoints"][i, names.index(meta["pick_part"])], mem_all["pick"][i])
        assert np.all(np.isfinite(mem_all["keypoints"][i, :len(names)]))
    # a folder made before the keypoints were stored loads without them
    import zipfile

    old = tmp_path / "old"
    old.mkdir()
    (old / "index.json").write_text((tmp_path / "index.json").read_text())
    for s in index["shards"]:
        with np.load(tmp_path / s["file"]) as z:
            np.savez(old / s["file"], **{k: z[k] for k in ("rgb", "depth", "pick", "place")})
    assert "keypoints" not in load_demos(old) and "keypoints" not in load_shard(old, "shard_00000.npz")
    assert "after_rgb" not in load_demos(old, outcomes=True)
    assert zipfile.is_zipfile(old / "shard_00000.npz")
    # outcomes (generate(outcomes=True)): the observation after each step, loaded only when asked for
    assert "after_rgb" not in load_demos(tmp_path, outcomes=True)
    with_out = tmp_path / "outcomes"
    generate(with_out, 66, seed=1, workers=1, progress=False, outcomes=True)
    assert "after_rgb" not in load_demos(with_out) and "after_rgb" not in load_shard(with_out, "shard_00000.npz")
    out = load_demos(with_out, outcomes=True)
    assert out["after_rgb"].shape == (66, 224, 224, 3) and out["after_keypoints"].shape == (66, N_KEYPOINTS, 2)
    assert np.array_equal(out["rgb"], mem["rgb"])                     # the inputs are unchanged
    assert not np.array_equal(out["after_rgb"][0], out["rgb"][0])     # a step changes the cloth


def test_outcomes_are_the_next_observation():
    """episode(outcomes=True): a step's after-observation is the next step's observation; the
    before-observations are the same with and without outcomes; shards carry them only if asked."""
    from t2f_lite.data.dataset import episode
    from t2f_lite.data.tasks import TASKS

    steps = TASKS["TF"].steps
    with_out, without = episode("trousers", steps, 5, 64, outcomes=True), episode("trousers", steps, 5, 64)
    assert "after_rgb" not in without[0]
    for a, b in zip(with_out, without):
        assert np.array_equal(a["rgb"], b["rgb"]) and np.allclose(a["pick"], b["pick"])
    assert np.array_equal(with_out[0]["after_rgb"], with_out[1]["rgb"])
    assert np.array_equal(with_out[0]["after_keypoints"], with_out[1]["keypoints"], equal_nan=True)
    assert "after_rgb" not in make_shard("train", 0, 0, 1, size=64)[0]
    assert "after_rgb" in make_shard("train", 0, 0, 1, size=64, outcomes=True)[0]


def test_damaged_shard_is_named(tmp_path):
    generate(tmp_path, 5, seed=0, workers=1, progress=False)
    shard = tmp_path / "shard_00000.npz"
    shard.write_bytes(shard.read_bytes()[:500])
    with pytest.raises(ValueError, match="damaged shard .*shard_00000.npz"):
        DemoDataset(tmp_path)[0]
    (tmp_path / "index.json").write_text("{not json")
    with pytest.raises(ValueError, match="damaged index"):
        DemoDataset(tmp_path)
    with pytest.raises(FileNotFoundError, match="python -m t2f_lite dataset"):
        DemoDataset(tmp_path / "nothing")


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
            train.run(demos, tmp_path / "m.pt", steps=1, progress=False)
        with pytest.raises(ValueError, match=f"train split only.*{cond}"):
            pretrain.run(demos, tmp_path / "s.pt", steps=1, progress=False)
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
            train.run(demos, tmp_path / "m.pt", tiny, steps=1, progress=False)
        check_train_split(demos, "training", ("train", "full", "open"))
    model = train.run(demos_from_records(full + opened), tmp_path / "f.pt", tiny, steps=1, batch=4,
                      progress=False, kind="full")
    assert model.meta["kind"] == "full"
    with pytest.raises(ValueError, match="kind must be one of"):
        train.run(demos_from_records(full), tmp_path / "g.pt", tiny, steps=1, progress=False, kind="product")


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
    """Phrase by phrase (not word by word): the instructions train.make_batch re-draws for training
    demonstrations (clean and DART) and the part captions of the grounding losses and pretraining
    contain no unseen part or garment phrasing and no unseen template's verb phrase, and each
    instruction parses back to a pick/place pair that is not an unseen task."""
    from t2f_lite.training import train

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
        for i, text in zip(idx, train.batch_instructions(demos, idx, rng)):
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
