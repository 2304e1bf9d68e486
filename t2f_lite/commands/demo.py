"""`python -m t2f_lite demo "Fold the T-shirt"`: the whole system on one command (algorithm 1,
system/pipeline.py); writes the episode folder.

Speech (--audio F.wav, or --say: espeak-ng speaks the command first): asr.hear prints what the
recogniser heard, the command it read and its confidence before anything moves. At or below
asr.CONFIDENCE it asks "Did you mean: ...? [y/N]" when stdin is a terminal; without one it stops
(exit 3) unless --yes is given. --garment names the garment on the table: a plan for another one is
refused, naming both. The episode record keeps what was heard, the readings, the confidence and
what was asked.

Exit codes: 0 folded; 2 a bad argument or a command that cannot be planned or executed; 3 speech
not acted on (nothing planned was heard, a plan for another garment, or an unsure reading not
confirmed)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from t2f_lite.perception.model import CHECKPOINTS, DEFAULT_CHECKPOINT, load_model
from t2f_lite.planning.planner import PlanError
from t2f_lite.robot.ur5 import UnreachableError
from t2f_lite.sim.garments import GARMENT_KINDS
from t2f_lite.sim.metrics import SUCCESS_MPD_M
from t2f_lite.system import asr
from t2f_lite.system.episode_files import write_episode
from t2f_lite.system.pipeline import run
from t2f_lite.training.options import DEVICES, resolve_device


def main(argv: list[str]) -> int:
    """`python -m t2f_lite demo "Fold the T-shirt" [--seed S] [--out DIR] [--audio F.wav] [--say]
    [--garment G] [--yes] [--checkpoint full|benchmark|PATH] [--device cpu|cuda|auto] [--json]
    [--no-html]`: the whole system on one command; writes the episode folder."""
    t_start = time.perf_counter()
    ap = argparse.ArgumentParser(prog="python -m t2f_lite demo", description=main.__doc__)
    ap.add_argument("command", nargs="?", default=None, help='e.g. "Fold the T-shirt"')
    ap.add_argument("--seed", type=int, default=0, help="the garment's random initial pose")
    ap.add_argument("--out", default="demo_out", help="episode folder (default: ./demo_out)")
    ap.add_argument("--audio", default=None, help="a .wav of the spoken command (ASR instead of text)")
    ap.add_argument("--say", action="store_true", help="speak the command with espeak-ng into "
                    "OUT/command.wav, then hear it (a speech round trip)")
    ap.add_argument("--garment", default=None, choices=GARMENT_KINDS,
                    help="the garment on the table; a plan for another one is refused (default: the plan's)")
    ap.add_argument("--yes", action="store_true", help="run an unsure spoken reading without asking "
                    f"(confidence at or below {asr.CONFIDENCE:g}; without a terminal the demo otherwise stops)")
    ap.add_argument("--policy", default="model", choices=("model", "oracle"),
                    help="model: the perception checkpoint (default); oracle: the expert stand-in")
    ap.add_argument("--checkpoint", default=DEFAULT_CHECKPOINT,
                    help=f"perception checkpoint: {' | '.join(CHECKPOINTS)} | PATH (default: {DEFAULT_CHECKPOINT}, "
                         "which knows every sub-task the planner writes; benchmark is the held-out one)")
    ap.add_argument("--json", action="store_true", help="end with one JSON line of the results")
    ap.add_argument("--no-html", action="store_true", help="skip the meshcat HTML (faster)")
    ap.add_argument("--device", default="cpu", choices=DEVICES, help="where the perception model runs (default cpu)")
    a = ap.parse_args(argv)
    try:                                                     # every check before any work
        device = resolve_device(a.device)
        policy = "oracle" if a.policy == "oracle" else None
        if policy is None and a.checkpoint not in CHECKPOINTS and not Path(a.checkpoint).is_file():
            raise ValueError(f"--checkpoint {a.checkpoint!r} is neither one of {', '.join(CHECKPOINTS)} nor a file")
        if a.audio is not None:
            if not asr.is_audio(a.audio):
                raise ValueError(f"--audio takes a .wav file, got {a.audio!r}")
            if not Path(a.audio).is_file():
                raise FileNotFoundError(f"audio file not found: {a.audio}")
            source = a.audio
        elif a.command is None:
            ap.print_usage(sys.stderr)
            raise ValueError('give a command, e.g. "Fold the T-shirt", or --audio file.wav')
        Path(a.out).mkdir(parents=True, exist_ok=True)      # an unwritable folder fails before the run
        if a.audio is None:
            source = str(asr.say(a.command, Path(a.out) / "command.wav")) if a.say else a.command
        speech = None
        if asr.is_audio(source):                             # heard, shown and confirmed before anything moves
            speech = asr.hear(source, garment=a.garment, yes=a.yes, ask=input if sys.stdin.isatty() else None,
                              say=lambda line: print(line, flush=True))
            source = speech.command
        model = None if policy else (a.checkpoint if device.type == "cpu" else load_model(a.checkpoint).to(device))
        ep = run(source, seed=a.seed, garment=a.garment, policy=policy, model=model, speech=speech)
        files = write_episode(ep, a.out, html=not a.no_html)
    except asr.NotHeard as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except (PlanError, ValueError, FileNotFoundError, RuntimeError, UnreachableError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: cannot write the episode folder {a.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - t_start
    print(f"plan ({len(ep.plan)} sub-tasks, {ep.garment}, seed {ep.seed}, policy {ep.policy}):")
    for i, s in enumerate(ep.plan, 1):
        print(f"  {i}. {s}")
    for note in ep.notes:
        print(f"  ({note})")
    which = f"the {ep.task} task's plan" if ep.task else "an open plan"
    print(f"metrics vs the expert executing the same plan ({which}):")
    for s in ep.metrics["steps"]:
        print(f"  step {s['step']}: MPD {1000 * s['mpd_m']:.1f} mm, IoU {s['iou']:.3f}, "
              f"success {s['success']}")
    print(f"  episode: final MPD {1000 * ep.metrics['final_mpd_m']:.1f} mm "
          f"(success < {1000 * SUCCESS_MPD_M:.1f} mm): {ep.metrics['success']}")
    print(f"wrote {a.out}/: {', '.join(Path(p).name for p in files.values())}")
    if a.json:
        print(json.dumps({"command": ep.input, "heard": ep.heard, "transcript": ep.transcript, "plan": ep.plan,
                          "task": ep.task, "seed": ep.seed, "policy": ep.policy,
                          "confidence": None if ep.speech is None else ep.speech["confidence"],
                          "asked": None if ep.speech is None else ep.speech["asked"],
                          "checkpoint": None if a.policy == "oracle" else str(a.checkpoint),
                          "success": ep.success, "final_mpd_m": ep.metrics["final_mpd_m"],
                          "steps": ep.metrics["steps"], "elapsed_s": round(elapsed, 3), "out": str(a.out)}))
    return 0
