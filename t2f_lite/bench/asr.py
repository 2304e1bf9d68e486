"""The speech benchmark (algorithm 1, line 1; paper section III-A):
`python -m t2f_lite bench asr [--fast] [--voices V,V,...] [--n N] [--threads T]`.

espeak-ng speaks the known commands (`plan --list`: language.commands) and the project's open
commands (experiments/open_commands.jsonl) with several voices; the recogniser (system/asr.py:
Whisper tiny.en, int8, T threads, the planner's prompt and mending) hears each utterance. Per voice
and overall:
- exact_heard_pct: the recogniser's best transcript has the typed command's words (case,
  punctuation and centre / center aside);
- exact_command_pct: the same for the command it chose (after alternatives and mending);
- same_plan_pct: the chosen command plans the same sub-tasks as the typed one (a command the planner
  refuses typed must be refused spoken);
- s_per_utterance: the recogniser's wall time per utterance (decoding, choosing, mending and
  scoring; not the synthesis); cpu_s_per_utterance: the CPU time of the process over the same span
  (with one thread, what the utterance costs one core, whatever else the machine is running).
`run` prints one JSON line per voice and returns the overall figures (the bench command prints
them as the last line).
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

from t2f_lite.data import language
from t2f_lite.experiments.planner_eval import read_open_commands
from t2f_lite.planning.planner import PlanError, plan
from t2f_lite.system import asr, spoken

VOICES = ("en-gb-x-rp", "en-us+f3", "en-029", "en-gb-scotland", "en+m3")
FAST_VOICES = ("en-gb-x-rp", "en-us+f3")
FAST_N = 3


def commands(n: int | None = None) -> list[tuple[str, str]]:
    """[(list, command)]: the known commands and the open ones; n: at most n of each list, spread
    evenly over it."""
    known = list(dict.fromkeys(c for _, c in language.commands("all")))
    open_ = [r["command"] for r in read_open_commands()]
    out = []
    for name, rows in (("known", known), ("open", open_)):
        if n is not None and n < len(rows):
            rows = [rows[round(i * (len(rows) - 1) / max(n - 1, 1))] for i in range(n)]
        out += [(name, c) for c in rows]
    return out


def _plan(text: str | None) -> list[str] | None:
    if text is None:
        return None
    try:
        return plan(text)
    except PlanError:
        return None


def _words(text: str | None) -> list[str]:
    return [w for w in spoken.heard_words(text or "") if w.isalpha()]


def _figures(rows: list[dict]) -> dict:
    n = len(rows)
    pct = lambda key: round(100.0 * sum(r[key] for r in rows) / n, 1)  # noqa: E731
    return {"utterances": n, "exact_heard_pct": pct("exact_heard"), "exact_command_pct": pct("exact_command"),
            "same_plan_pct": pct("same_plan"), "s_per_utterance": round(sum(r["s"] for r in rows) / n, 3),
            "cpu_s_per_utterance": round(sum(r["cpu_s"] for r in rows) / n, 3),
            "max_s": round(max(r["s"] for r in rows), 3)}


def run(fast: bool = False, voices: Sequence[str] | str | None = None, n: int | None = None,
        threads: int = asr.THREADS, out=sys.stdout, misses: bool = False) -> dict:
    """The overall figures (see the module docstring); one JSON line per voice goes to `out`.
    voices: espeak-ng voice names (default VOICES; --fast: FAST_VOICES); n: commands per list (known,
    open; default all; --fast: FAST_N); misses: list the utterances whose plan differs."""
    if isinstance(voices, str):
        voices = [v for v in voices.split(",") if v]
    voices = tuple(voices or (FAST_VOICES if fast else VOICES))
    n = FAST_N if fast and n is None else n
    if n is not None and (not isinstance(n, int) or n < 1):
        raise ValueError(f"--n must be a positive integer, got {n!r}")
    cmds = commands(n)
    typed = {c: _plan(c) for _, c in cmds}
    asr.load_model(threads)  # loading (and the model's checksum) is not part of an utterance's time
    rows_all, missed = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for voice in voices:
            rows = []
            for i, (which, c) in enumerate(cmds):
                wav = asr.say(c, Path(tmp) / f"u{i}.wav", voice=voice)
                t, cpu = time.perf_counter(), time.process_time()
                got = asr.recognise(wav, threads)
                s, cpu = time.perf_counter() - t, time.process_time() - cpu
                same = (got["plan"] if got["command"] is not None else None) == typed[c]
                rows.append({"list": which, "s": s, "cpu_s": cpu, "same_plan": same,
                             "exact_heard": _words(got["heard"]) == _words(c),
                             "exact_command": _words(got["command"]) == _words(c)})
                if not same:
                    missed.append({"voice": voice, "typed": c, "heard": got["heard"], "command": got["command"],
                                   "how": got["how"]})
            print(json.dumps({"voice": voice, **_figures(rows),
                              **{f"{k}_same_plan_pct": _figures([r for r in rows if r["list"] == k])["same_plan_pct"]
                                 for k in ("known", "open")}}), file=out, flush=True)
            rows_all += rows
    overall = {"voice": "all", "voices": list(voices), "threads": threads, **_figures(rows_all),
               **{f"{k}_same_plan_pct": _figures([r for r in rows_all if r["list"] == k])["same_plan_pct"]
                  for k in ("known", "open")}}
    if misses:
        overall["misses"] = missed
    return overall
