"""ASR (algorithm 1, line 1): the bundled Whisper tiny.en (checked by SHA-256, loaded offline), the
planner's words as its prompt, mending onto a command the planner plans, refusals that name what was
heard, the short speech benchmark on espeak-ng voices, WAV reading, resampling and the errors."""
from __future__ import annotations

import io as stdio
import json
import os
import shutil
import socket
import wave

import numpy as np
import pytest

from t2f_lite.data import language
from t2f_lite.planning import grammar as G
from t2f_lite.planning.planner import plan
from t2f_lite.system import asr, spoken

HAS_ESPEAK = shutil.which("espeak-ng") is not None
IN_CI = bool(os.environ.get("CI"))
if IN_CI and not HAS_ESPEAK:        # CI installs it (.ci/run): a missing one must not skip the ASR spec
    raise RuntimeError("CI is set but espeak-ng is not installed: the ASR tests would be skipped")
needs_espeak = pytest.mark.skipif(not HAS_ESPEAK, reason="espeak-ng is not installed (apt-get install "
                                  "espeak-ng; .ci/run installs it): no synthesised speech to test on")


# --------------------------------------------------------------------------------------------------
# the model: bundled, checked, offline

def test_bundled_model_is_found_and_its_checksum_matches():
    path = asr.check_model()
    assert (path / "model.bin").is_file() and (path / "tokenizer.json").is_file()
    assert asr.sha256(path / "model.bin") == asr.MODEL_SHA256


def test_a_different_or_missing_model_file_is_a_clear_error(tmp_path):
    (tmp_path / "model.bin").write_bytes(b"not the model")
    with pytest.raises(ValueError, match="SHA-256 .* not the .* recorded"):
        asr.check_model(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing"):
        asr.check_model(tmp_path / "nowhere")


def test_the_model_loads_and_decodes_without_the_network(monkeypatch):
    def no_network(*args, **kwargs):
        raise AssertionError("the recogniser tried to reach the network")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)
    asr.load_model.cache_clear()
    model, tokenizer = asr.load_model(1)
    assert os.environ.get("HF_HUB_OFFLINE") == "1" and not model.model.is_multilingual
    got = asr.recognise(np.zeros(8000, np.int16))       # half a second of silence
    assert got["command"] is None and got["audio"] is None
    with pytest.raises(ValueError, match="threads"):
        asr.load_model(0)


# --------------------------------------------------------------------------------------------------
# the planner's words

def test_vocabulary_and_prompt_come_from_the_grammar():
    vocab = spoken.vocabulary()
    for group in (G.SIDES, G.NOUNS_SAID, G.PLURALS_SAID, G.QUANTIFIERS, *G.GARMENTS.values()):
        for phrase in group:
            assert set(G.words(phrase)) <= vocab, phrase
    for _, c in language.commands("all"):
        assert all(w in vocab for w in spoken.heard_words(c) if w.isalpha()), c
    p = spoken.prompt()
    for word in ("towel", "T-shirt", "trousers", "left", "right", "top", "bottom", "corner", "sleeve",
                 "leg", "collar", "hem", "waist", "centre", "then", "half"):
        assert word in p, word
    examples = p.split(". ")[-1].rstrip(".").split(", then ")
    assert len(examples) == 3
    for e in examples:   # the prompt's example commands are commands the planner plans, one per garment
        assert plan(e), e


def test_near_words_cover_letters_sounds_plurals_numbers_and_run_together_words():
    assert "left" in spoken.near("lift") and "right" in spoken.near("write")
    assert "four" in spoken.near("for") and spoken.near("4")[0] == "four"
    assert spoken.near("center")[0] == "centre" and "sleeves" in spoken.near("sleeve")
    assert "of" in spoken.near("on") and "shirt in" in spoken.near("shorting")
    assert spoken.near("left")[0] == "left"
    assert spoken.sound("right") == spoken.sound("write") and spoken.sound("centre") == spoken.sound("center")
    assert spoken.edit_distance("lift", "left") == 1 and spoken.edit_distance("", "abc") == 3


def test_mends_come_fewest_edits_first_and_offer_of_before_the_garment():
    words = spoken.heard_words("Fold the lift sleeve on the T-shirt to the centre.")
    found = spoken.mends(words, 2)
    assert found[0] == (words, [])
    edits = [len(e) for _, e in found]
    assert edits == sorted(edits)
    texts = [spoken.sentence(w) for w, _ in found]
    assert "Fold the left sleeve of the T-shirt to the centre" in texts
    assert spoken.sentence(spoken.heard_words("fold the tee shirt, then fold it.")) == "Fold the tee shirt, then fold it"
    assert spoken.sentence(["fold", "the", "tshirt", "."]) == "Fold the T-shirt"


def test_choose_takes_what_was_heard_an_alternative_or_a_mend():
    heard = asr.choose([("Fold the left sleeve of the T-shirt to the centre.", -0.1)])
    assert heard["how"] == "heard" and heard["command"] == "Fold the left sleeve of the T-shirt to the centre"
    assert heard["plan"] == plan(heard["command"])
    alt = asr.choose([("Fold the same tab.", -0.1), ("Fold the T-shirt.", -0.2)])
    assert alt["how"] == "alternative" and alt["command"] == "Fold the T-shirt" and alt["heard"] == "Fold the same tab."
    mended = asr.choose([("Fold the lift sleeve of the T-shirt to the centre.", -0.1)])
    assert mended["how"] == "mended" and ("lift", "left") in mended["edits"]
    assert mended["plan"] == plan("Fold the left sleeve of the T-shirt to the centre")


def test_what_names_another_action_or_garment_is_refused_as_heard_never_mended():
    for text in ("Iron the towel.", "Fold the jacket.", "Wash the shirt."):
        out = asr.choose([(text, -0.1)])
        assert out["command"] is None and out["heard"] == text and out["reason"], text
        assert text in asr.refusal(out, "x.wav") and "x.wav" in asr.refusal(out, "x.wav")
    nothing = asr.choose([])
    assert nothing["command"] is None and "heard nothing" in asr.refusal(nothing)


def test_reading_cost_counts_the_words_the_grammar_cannot_place():
    assert asr.reading_cost("Fold the left sleeve of the T-shirt to the centre") == 0
    assert asr.reading_cost("Fold one leg of the trousers onto the other") == 0
    assert asr.reading_cost("Fold the lift sleeve of the T-shirt to the centre") == 1
    assert asr.reading_cost("Fold the left in sleeve") == 1
    assert asr.reading_cost("Bring the bottom lift corner of the towel to the top right corner") == 1
    assert asr.reading_cost("Fold the shorting half") >= 1


# --------------------------------------------------------------------------------------------------
# speech

@needs_espeak
def test_short_speech_benchmark_prints_one_line_per_voice_and_plans_as_typed():
    """The bench's short version: 3 known and 3 open commands (spread over the lists), two espeak-ng
    voices. Every one must plan the same sub-tasks as the typed command."""
    from t2f_lite.bench import asr as bench

    out = stdio.StringIO()
    overall = bench.run(fast=True, out=out, misses=True)
    lines = [json.loads(line) for line in out.getvalue().splitlines()]
    assert [line["voice"] for line in lines] == list(bench.FAST_VOICES)
    assert overall["utterances"] == 2 * 2 * bench.FAST_N and overall["voice"] == "all"
    for key in ("exact_heard_pct", "exact_command_pct", "same_plan_pct", "s_per_utterance"):
        assert key in overall and all(key in line for line in lines)
    assert overall["same_plan_pct"] == 100.0, overall["misses"]


@needs_espeak
def test_recognise_keeps_what_was_heard_and_the_command(tmp_path):
    wav = asr.say("Fold the top left corner of the towel to the bottom right corner", tmp_path / "a.wav",
                  voice="en-gb-x-rp")
    out = asr.recognise(wav)
    assert out["audio"] == str(wav) and out["heard"] and out["hypotheses"][0] == out["heard"]
    assert out["plan"] == plan("Fold the top left corner of the towel to the bottom right corner")
    assert asr.transcribe(wav) == out["command"]


@needs_espeak
def test_demo_says_prints_heard_and_command_before_it_runs_and_keeps_both(tmp_path, capsys):
    from t2f_lite.commands import demo

    rc = demo.main(["Fold the left sleeve of the T-shirt to the centre", "--say", "--out", str(tmp_path / "d"),
                    "--policy", "oracle", "--no-html", "--json"])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0
    assert lines[0].startswith("heard: ") and lines[1].startswith("command: ") and lines[2].startswith("plan (")
    rec = json.loads((tmp_path / "d" / "episode.json").read_text())
    assert rec["heard"] and rec["transcript"] and rec["input"].endswith("command.wav")
    assert rec["speech"]["command"] == rec["transcript"]
    assert rec["plan"] == plan("Fold the left sleeve of the T-shirt to the centre")


def _write(path, x, rate, channels=1, width=2):
    with wave.open(str(path), "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(width)
        w.setframerate(rate)
        w.writeframes(x.tobytes())


def _samples(path):
    with wave.open(str(path)) as w:
        return w.getframerate(), np.frombuffer(w.readframes(w.getnframes()), "<i2")


@needs_espeak
def test_other_rates_and_stereo_are_resampled_to_16k_mono(tmp_path):
    src = asr.say("Fold the T-shirt", tmp_path / "a.wav")
    rate, x = _samples(src)
    y = np.round(asr.resample(x, rate, 44100)).clip(-32768, 32767).astype("<i2")
    _write(tmp_path / "b.wav", np.stack([y, y], 1), 44100, channels=2)
    assert asr.transcribe(tmp_path / "b.wav") == "Fold the T-shirt"
    assert abs(len(asr.read_wav(tmp_path / "b.wav")) - len(x) * 16000 / rate) <= 2


def test_resample_keeps_a_tone():
    t = np.arange(22050) / 22050
    y = asr.resample(np.sin(2 * np.pi * 440 * t), 22050, 16000)
    assert len(y) == 16000
    spec = np.abs(np.fft.rfft(y))
    assert abs(int(spec.argmax()) - 440) <= 1


def test_missing_file_and_not_a_wav_give_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="audio file not found"):
        asr.transcribe(tmp_path / "nope.wav")
    fake = tmp_path / "fake.wav"
    fake.write_text("this is not audio")
    with pytest.raises(ValueError, match="not a PCM WAV"):
        asr.transcribe(fake)
    empty = tmp_path / "empty.wav"
    _write(empty, np.zeros(0, "<i2"), 16000)
    with pytest.raises(ValueError, match="holds no audio"):
        asr.transcribe(empty)
    long = tmp_path / "long.wav"
    _write(long, np.zeros(16000 * 31, "<i2"), 16000)
    with pytest.raises(ValueError, match="must be shorter"):
        asr.transcribe(long)


def test_truncated_wav_is_a_clear_error_or_loses_its_partial_frame(tmp_path):
    for name, channels, cut in (("mono.wav", 1, 1), ("stereo.wav", 2, 3), ("frame.wav", 2, 2)):
        p = tmp_path / name
        _write(p, np.ones((1600, channels), "<i2"), 16000, channels=channels)
        p.write_bytes(p.read_bytes()[:-cut])
        if cut % 2:  # cut inside a 2-byte sample
            with pytest.raises(ValueError, match="truncated or damaged"):
                asr.read_wav(p)
        else:        # cut after the left sample of the last stereo frame
            assert len(asr.read_wav(p)) == 1599


def test_silence_recognises_no_command(tmp_path):
    p = tmp_path / "quiet.wav"
    _write(p, np.zeros(16000, "<i2"), 16000)
    with pytest.raises(ValueError, match="no command the planner can plan was recognised"):
        asr.transcribe(p)


def test_say_without_espeak_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(asr.shutil, "which", lambda name: None)
    with pytest.raises(RuntimeError, match="espeak-ng is not installed"):
        asr.say("Fold the T-shirt", tmp_path / "x.wav")
    assert not (tmp_path / "x.wav").exists()


@needs_espeak
@pytest.mark.parametrize("kw", [{"voice": "en us; rm"}, {"speed": 10}, {"text": ""}])
def test_say_refuses_bad_arguments(tmp_path, kw):
    args = {"text": "Fold the shirt", "voice": "en-us", "speed": 150, **kw}
    with pytest.raises(ValueError):
        asr.say(args["text"], tmp_path / "x.wav", voice=args["voice"], speed=args["speed"])


def test_is_audio():
    assert asr.is_audio("cmd.WAV") and not asr.is_audio("Fold the T-shirt") and not asr.is_audio(3)
