"""The speech benchmark (algorithm 1, line 1; paper section III-A):
`python -m t2f_lite bench asr [--fast] [--split held|tune] [--tune] [--models M,M] [--voices V,V,...]
[--n N] [--threads T]`.

espeak-ng speaks the known commands (`plan --list`: language.commands) and the open commands
(experiments/open_commands.jsonl); each recogniser of system/asr.py (MODELS, those installed) hears
every utterance through asr.listen and asr.choose, and asr.confirm decides as the demo does with no
terminal: run, ask, or refuse. The voices and the commands are split in two disjoint halves:
- tune: TUNE_VOICES and the even-numbered commands of each list; `--tune` searches EDIT_GRID x
  CONFIDENCE_GRID there for asr.EDIT_COST and asr.CONFIDENCE (fewest wrong plans executed, then most
  utterances run (or refused) right without asking) and prints the best pair;
- held (the default): HELD_VOICES and the odd-numbered commands, never used for tuning.
Per model, voice and overall:
- same_plan_pct: the chosen reading plans the typed command's sub-tasks (a command the planner
  refuses typed must be refused spoken);
- wrong_executed_pct: a plan that is not the typed one runs without asking (the worst failure);
- asked_pct: "Did you mean ...?" is asked (no terminal: the demo stops, exit 3); refused_pct: no
  reading plans (or, typed refused too, counted in same_plan);
- exact_heard_pct: the best transcript has the typed command's words;
- cpu_s_per_utterance: the process's CPU time for listen and choose (with one thread, what an
  utterance costs one core, whatever else the machine runs), s_per_utterance its wall time.
The per-voice JSON lines go to `out`; run returns the overall figures per model.
"""
from __future__ import annotations

import itertools
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

from t2f_lite import io
from t2f_lite.data import language
from t2f_lite.experiments.planner_eval import read_open_commands
from t2f_lite.planning.planner import PlanError, plan
from t2f_lite.system import asr, spoken

TUNE_VOICES = ("en-gb-x-rp", "en-us+f3", "en-029")
HELD_VOICES = ("en-gb-scotland", "en-us-nyc", "en-gb-x-gbclan", "en-gb-x-gbcwmd")
FAST_N = 3
EDIT_GRID = (0.05, 0.1, 0.15, 0.2, 0.3)
CONFIDENCE_GRID = tuple(round(0.02 * k, 2) for k in range(26))


def commands(split: str = "held", n: int | None = None) -> list[tuple[str, str]]:
    """[(list, command)]: the known and the open commands of a split (tune: even positions in each
    list, held: odd); n: at most n of each list, spread evenly over it."""
    if split not in ("tune", "held"):
        raise ValueError(f"split must be 'tune' or 'held', got {split!r}")
    known = list(dict.fromkeys(c for _, c in language.commands("all")))
    open_ = [r["command"] for r in read_open_commands()]
    out = []
    for name, rows in (("known", known), ("open", open_)):
        rows = rows[0::2] if split == "tune" else rows[1::2]
        if n is not None and n < len(rows):
            rows = [rows[round(i * (len(rows) - 1) / max(n - 1, 1))] for i in range(n)]
        out += [(name, c) for c in rows]
    return out


def _plan(text: str) -> list[str] | None:
    try:
        return list(plan(text))
    except PlanError:
        return None


def _words(text: str | None) -> list[str]:
    return [w for w in spoken.heard_words(text or "") if w.isalpha()]


def outcome(hypotheses: list, typed: list[str] | None, edit_cost: float, threshold: float,
            readings: list[dict] | None = None) -> dict:
    """What the demo without a terminal does with one utterance: the reading asr.choose picks, then
    asr.confirm (threshold: the confidence below which it asks). {"same_plan", "wrong_executed",
    "asked", "refused", "command"}."""
    got = asr.choose(hypotheses, edit_cost, readings)
    h = asr.Heard(audio=None, model="", **{k: got[k] for k in ("heard", "hypotheses", "readings", "command",
                                                                "plan", "confidence", "reason", "notes")})
    kind = "run"
    try:
        asr.confirm(h, threshold=threshold)
    except asr.NotHeard as exc:
        kind = exc.kind
    same = h.plan == typed
    return {"same_plan": same, "wrong_executed": kind == "run" and not same, "asked": kind == "unsure",
            "refused": kind == "refused", "command": h.command, "confidence": h.confidence}


def _figures(rows: list[dict]) -> dict:
    n = max(len(rows), 1)
    pct = lambda key: round(100.0 * sum(r[key] for r in rows) / n, 1)  # noqa: E731
    return {"utterances": len(rows), "same_plan_pct": pct("same_plan"), "wrong_executed": sum(r["wrong_executed"] for r in rows),
            "wrong_executed_pct": pct("wrong_executed"), "asked_pct": pct("asked"), "refused_pct": pct("refused"),
            "exact_heard_pct": pct("exact_heard"),
            "cpu_s_per_utterance": round(sum(r["cpu_s"] for r in rows) / n, 3),
            "s_per_utterance": round(sum(r["s"] for r in rows) / n, 3),
            "max_cpu_s": round(max((r["cpu_s"] for r in rows), default=0.0), 3)}


def installed_models() -> list[str]:
    """The recognisers of asr.MODELS whose packages are installed."""
    out = []
    for name in asr.MODELS:
        try:
            asr.model_folders(name)
            out.append(name)
        except FileNotFoundError:
            pass
    return out


def tune(rows: list[dict]) -> dict:
    """The (edit_cost, confidence) of EDIT_GRID x CONFIDENCE_GRID with the fewest wrong plans
    executed, then the most right plans run without asking, then the smallest pair; rows: the
    utterances' {"hypotheses", "typed"}."""
    best = None
    made = [asr.candidates(r["hypotheses"]) for r in rows]
    for cost, conf in itertools.product(EDIT_GRID, CONFIDENCE_GRID):
        got = [outcome(r["hypotheses"], r["typed"], cost, conf, m) for r, m in zip(rows, made)]
        wrong = sum(g["wrong_executed"] for g in got)
        right = sum(g["same_plan"] and not g["asked"] for g in got)
        same = sum(g["same_plan"] for g in got)
        key = (wrong, -right, -same, conf, cost)
        if best is None or key < best[0]:
            best = (key, {"edit_cost": cost, "confidence": conf, "wrong_executed": wrong,
                          "run_right": right, "same_plan": same, "utterances": len(rows)})
    return best[1]


def run(fast: bool = False, split: str = "held", voices: Sequence[str] | str | None = None, n: int | None = None,
        models: Sequence[str] | str | None = None, threads: int = asr.THREADS, tune_constants: bool = False,
        out=sys.stdout, misses: bool = False, save: str | None = None) -> dict:
    """{model: overall figures} (see the module docstring); one JSON line per model and voice goes to
    `out`. split: held (HELD_VOICES, odd commands) or tune (TUNE_VOICES, even commands); voices:
    espeak-ng voice names instead of the split's (--fast: its first two); n: commands per list
    (--fast: FAST_N); models: asr.MODELS names (default: the installed ones); tune_constants: search
    the two constants (on the tune split) and add them; misses: list the utterances not run right;
    save: a JSON file for every utterance's transcripts (`tune` can be run again on them)."""
    if isinstance(voices, str):
        voices = [v for v in voices.split(",") if v]
    if isinstance(models, str):
        models = [m for m in models.split(",") if m]
    split = "tune" if tune_constants else split
    default = TUNE_VOICES if split == "tune" else HELD_VOICES
    voices = tuple(voices or (default[:2] if fast else default))
    n = FAST_N if fast and n is None else n
    if n is not None and (not isinstance(n, int) or n < 1):
        raise ValueError(f"--n must be a positive integer, got {n!r}")
    models = list(models or installed_models())
    for m in models:
        asr.model_folders(m)  # a clear error for a missing or unknown model before any work
    cmds = commands(split, n)
    typed = {c: _plan(c) for _, c in cmds}
    result, saved = {}, []
    with tempfile.TemporaryDirectory() as tmp:
        wavs = {(v, i): asr.say(c, Path(tmp) / f"{v}_{i}.wav", voice=v) for v in voices for i, (_, c) in enumerate(cmds)}
        for m in models:
            asr.load_model(m, threads)  # loading (and the checksum) is not part of an utterance's time
            rows_all, missed = [], []
            for v in voices:
                rows = []
                for i, (which, c) in enumerate(cmds):
                    samples = asr.read_wav(wavs[(v, i)])
                    t, cpu = time.perf_counter(), time.process_time()
                    hyps = asr.listen(samples, m, threads)
                    got = outcome(hyps, typed[c], asr.EDIT_COST, asr.CONFIDENCE)
                    s, cpu = time.perf_counter() - t, time.process_time() - cpu
                    rows.append({"list": which, "s": s, "cpu_s": cpu, "hypotheses": hyps, "typed": typed[c],
                                 "exact_heard": _words(hyps[0][0] if hyps else "") == _words(c), **got})
                    if not (got["same_plan"] and not got["asked"]) and misses:
                        missed.append({"voice": v, "typed": c, "heard": hyps[0][0] if hyps else "",
                                       "command": got["command"], "confidence": got["confidence"],
                                       "asked": got["asked"], "wrong_executed": got["wrong_executed"]})
                print(json.dumps({"model": m, "split": split, "voice": v, **_figures(rows)}), file=out, flush=True)
                saved += [{"model": m, "voice": v, "command": c, "typed": r["typed"], "hypotheses": r["hypotheses"],
                           "cpu_s": r["cpu_s"]} for (_, c), r in zip(cmds, rows)]
                rows_all += rows
            fig = {"model": m, "split": split, "voices": list(voices), "commands": len(cmds), "threads": threads,
                   "edit_cost": asr.EDIT_COST, "confidence": asr.CONFIDENCE, **_figures(rows_all),
                   **{f"{k}_same_plan_pct": _figures([r for r in rows_all if r["list"] == k])["same_plan_pct"]
                      for k in ("known", "open")}}
            if tune_constants:
                fig["tuned"] = tune(rows_all)
            if misses:
                fig["misses"] = missed
            result[m] = fig
    if save:
        io.write_json(save, saved, indent=None)
    result["tuned_on"] = {"voices": list(TUNE_VOICES), "commands": "even positions of the known and open lists"}
    result["held_out"] = {"voices": list(HELD_VOICES), "commands": "odd positions of the known and open lists"}
    return result
