"""The whole system, algorithm 1 of the paper ("Language-driven Task Planning and Action Execution").

    L_q <- f_asr(S)                       asr.hear (the caller's step: a WAV file -> asr.Heard, its
                                          command and confidence); run() takes the text
    L = (l_1..l_n) <- M_T(p, L_q)         planner.plan (rule-based backend by default)
    for t = 1..n:
        o_t <- observe()                  rendering.render: RGB-D of the cloth (section III-A)
        box, mask, crop                   segment.segment (Grounding DINO + SAM stand-in, III-C)
        a_t <- M_V(o_t, l_t)              model.predict: pick / place heatmaps and pixels (III-C)
        pixel -> 3D                       pixel_to_3d: depth + intrinsics -> world -> UR5 base (III-D)
        M_A(a_t)                          primitives.pick_place_trajectory: IK, grasp / move / place
                                          cloth.pick_place along the tool path (the simulator)

`run` returns an Episode record. Every plan is scored against the expert: the expert executes the
same sub-tasks from the same initial state, and every step is compared as in the protocol (section
IV-B): MPD and mask IoU against the expert's state after that step, episode success = final MPD <
SUCCESS_MPD_M. The plan is also matched to the five tasks (`task_of_plan`: a plan equal to a task's
plan is that task, whatever the command's wording). Unlike protocol.evaluate, every step here is the
system's own (no step is handed to the expert): this is the end-to-end demo, not the benchmark table.
The perception module is the full checkpoint by default (model.DEFAULT_CHECKPOINT), which knows
every sub-task the planner can write; `model="benchmark"` runs the held-out benchmark one.

episode_files.write_episode writes the episode folder; the command line is
`python -m t2f_lite demo "Fold the T-shirt"` (commands/demo.py).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from t2f_lite.data import language
from t2f_lite.data.protocol import oracle_policy, stateful
from t2f_lite.data.tasks import TASKS, SubTask, Task, run_oracle
from t2f_lite.perception.model import PerceptionModel, cached_model, predict
from t2f_lite.planning import planner
from t2f_lite.robot.pixel_to_3d import pixel_depth, pixel_to_base, pixel_to_world
from t2f_lite.robot.primitives import pick_place_trajectory, tool_path_world
from t2f_lite.robot.ur5 import UnreachableError
from t2f_lite.sim.camera import IMAGE_SIZE
from t2f_lite.sim.cloth import Cloth, copy_cloth, make_garment, pick_place
from t2f_lite.sim.garments import GARMENT_KINDS
from t2f_lite.sim.metrics import SUCCESS_MPD_M, mask_iou, mpd
from t2f_lite.sim.rendering import cloth_mask, render
from t2f_lite.perception import segment
from t2f_lite.system import asr

# the five tasks' main commands (the first seen phrasing of each) and another phrasing of each (the
# second): what the demo benchmark runs
DEMO_COMMANDS = {task: v["seen"][0] for task, v in language.COMMANDS.items()}
OTHER_COMMANDS = {task: v["seen"][1] for task, v in language.COMMANDS.items()}

Predictor = Callable[[np.ndarray, np.ndarray, str], dict]


@dataclass
class Episode:
    """The record of one run of algorithm 1.

    input: the command text, or the WAV file it was heard in; transcript: L_q, the command planned
    (for speech: the reading asr.hear chose); heard: what the recogniser heard (None for text);
    speech: the recogniser's record (asr.Heard.record: the transcripts, the readings, the
    confidence and what was asked; None for text); plan: [l_1, ..., l_n];
    garment, seed; task: the task the plan is (task_of_plan), or None for an open plan; policy: what
    predicted the actions; initial / final: cloth states; steps: one dict per sub-task (see run);
    metrics: the comparison with the expert executing the same plan (score_against_oracle);
    timings: seconds per stage; notes: the defaults the planner stated (e.g. the direction of a fold
    in half), when it states any.
    """

    input: str
    transcript: str
    plan: list
    garment: str
    seed: int
    task: str | None
    policy: str
    initial: Cloth
    final: Cloth
    steps: list = field(default_factory=list)
    metrics: dict | None = None
    oracle_states: list | None = None
    timings: dict = field(default_factory=dict)
    size: int = IMAGE_SIZE
    heard: str | None = None
    speech: dict | None = None
    notes: list = field(default_factory=list)

    @property
    def success(self) -> bool | None:
        """Episode success against the expert (None only before run() scored the episode)."""
        return None if self.metrics is None else bool(self.metrics["success"])


# --------------------------------------------------------------------------------------------------
# the perception module: the full checkpoint by default, or any policy

def make_predictor(model=None, policy=None, get_state: Callable[[], Cloth] | None = None
                   ) -> tuple[Predictor, str]:
    """A predictor (rgb, depth, instruction) -> {"pick", "place", "heat_pick", "heat_place"} and its name.

    policy: 'oracle' (the expert reading the cloth state: a stand-in for checks), a protocol-style
    policy (rgb, depth, instruction) -> (pick, place), or a factory get_state -> policy marked with
    protocol.stateful. Policies give no heatmaps (None). Otherwise model: a PerceptionModel, a
    checkpoint ("full", "benchmark" or a path; model.cached_model), or None for the full one.
    """
    if policy is not None:
        if isinstance(policy, str):
            if policy != "oracle":
                raise ValueError(f"policy must be 'oracle' or a callable, got {policy!r}")
            policy, name = stateful(oracle_policy), "oracle"
        else:
            name = getattr(policy, "__name__", type(policy).__name__)
        if not callable(policy):
            raise ValueError(f"policy must be callable, got {type(policy).__name__}")
        if getattr(policy, "needs_state", False):
            if get_state is None:
                raise ValueError("a stateful policy needs the cloth state getter")
            policy = policy(get_state)

        def predictor(rgb, depth, instruction):
            pick, place = policy(rgb, depth, instruction)
            return {"pick": tuple(map(float, pick)), "place": tuple(map(float, place)),
                    "heat_pick": None, "heat_place": None}
        return predictor, name
    if not isinstance(model, PerceptionModel):
        model = cached_model(model)

    def predictor(rgb, depth, instruction):
        return predict(model, rgb, depth, instruction)
    return predictor, "model"


# --------------------------------------------------------------------------------------------------
# algorithm 1

def plan_steps(subtasks: list[str], garment: str | None = None) -> tuple[str, tuple[SubTask, ...]]:
    """(garment, the expert's SubTasks) of a plan's canonical sub-task instructions
    (planner.check_subtask: every sub-task names the garment, the same in all)."""
    steps, kind = [], garment
    for text in subtasks:
        pick, place, kind = planner.check_subtask(text, kind)
        steps.append(SubTask(pick, place))
    return kind, tuple(steps)


def task_of_plan(garment: str, steps: tuple[SubTask, ...]) -> str | None:
    """The task whose plan the steps are (same garment, same pick and place parts in order), or None."""
    pairs = [(s.pick, s.place) for s in steps]
    for name, t in TASKS.items():
        if t.garment == garment and pairs == [(s.pick, s.place) for s in t.steps]:
            return name
    return None


def run(command: str, *, seed: int = 0, garment: str | None = None, model=None, policy=None, backend=None,
        size: int = IMAGE_SIZE, robot: bool = True, speech: asr.Heard | None = None) -> Episode:
    """Algorithm 1 end to end: text -> plan -> (observe, segment, predict, pixel to 3D, UR5
    primitives, simulate) per sub-task -> Episode.

    command: the command text (for speech, hear it first: `asr.hear(wav_path)` gives the command and
    the record to pass as `speech`). seed: the garment's random initial pose. garment: the garment on
    the table (default: the one the plan names; a plan for another one is refused, naming both).
    model / policy: the perception module (see make_predictor; default: the full checkpoint).
    backend: the planner backend (default rule-based). size: the image side. robot: plan the UR5's
    joint trajectory through IK and let the cloth follow its tool path; False uses the simulator's
    own lift-and-place arc (no IK). speech: the asr.Heard the command came from (its command must be
    `command`); the episode keeps its record and its audio path as input.

    Every argument is checked before any work (planning, loading or simulating).
    Each step dict holds: instruction, rgb (H, W, 3), depth (H, W), mask (H, W), box, heat_pick,
    heat_place (H, W or None), pick_px / place_px (u, v), pick_world / place_world (3,),
    pick_base / place_base (3,), trajectory (primitives.Trajectory or None), result (pick_place's
    report), frames (list of (N, 3) particle positions of the fold), state (the Cloth after).
    Raises ValueError for a bad argument (naming what is allowed) or a plan for another garment,
    PlanError for a command the planner cannot plan, UnreachableError for a point the UR5 cannot reach.
    """
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if garment is not None and garment not in GARMENT_KINDS:
        raise ValueError(f"unknown garment {garment!r}; allowed: {', '.join(GARMENT_KINDS)}")
    if not isinstance(size, (int, np.integer)) or isinstance(size, bool) or size < 32:
        raise ValueError(f"size must be an integer image side of at least 32 px, got {size!r}")
    if asr.is_audio(command):
        raise ValueError(f"run() takes the command text, got the audio file {str(command)!r}; hear it first: "
                         "heard = asr.hear(path); run(heard.command, speech=heard)")
    if not isinstance(command, str):
        raise ValueError(f"run() takes a command text, got {type(command).__name__}")
    if speech is not None and (not isinstance(speech, asr.Heard) or speech.command != command):
        raise ValueError("speech must be the asr.Heard whose command is the text given")
    timings: dict = {}
    t0 = time.perf_counter()
    cloth = None
    predictor, policy_name = make_predictor(model, policy, get_state=lambda: cloth)  # the checkpoint, checked
    t = time.perf_counter()
    scene = planner.describe_scene(garment) if garment is not None else None
    planned = planner.plan(command, scene=scene, backend=backend)
    subtasks, notes = list(planned), list(getattr(planned, "notes", None) or [])
    timings["plan_s"] = time.perf_counter() - t
    kind, expert_steps = plan_steps(subtasks)
    if garment is not None and kind != garment:
        said = {"tshirt": "T-shirt"}
        raise ValueError(f"the plan for {command!r} folds the {said.get(kind, kind)}, but the garment on the table "
                         f"is the {said.get(garment, garment)}; nothing was moved")
    cloth = make_garment(kind, int(seed))
    initial = copy_cloth(cloth)
    predictor, policy_name = make_predictor(model, policy, get_state=lambda: cloth)
    task = task_of_plan(kind, expert_steps)
    for k in ("perception_s", "robot_s", "sim_s"):
        timings[k] = 0.0
    steps = []
    for i, instruction in enumerate(subtasks):
        rgb, depth = render(cloth, size)
        t = time.perf_counter()
        seg = segment.segment(rgb, depth)
        out = predictor(seg["rgb"], seg["depth"], instruction)
        timings["perception_s"] += time.perf_counter() - t
        pick_px, d_pick = pixel_depth(out["pick"], depth, "the perception module")
        place_px, d_place = pixel_depth(out["place"], depth, "the perception module")
        pick_w = pixel_to_world(*pick_px, d_pick, size)[0]
        place_w = pixel_to_world(*place_px, d_place, size)[0]
        pick_b = pixel_to_base(*pick_px, d_pick, size)[0]
        place_b = pixel_to_base(*place_px, d_place, size)[0]
        traj = None
        t = time.perf_counter()
        if robot:
            try:
                traj = pick_place_trajectory(pick_w, place_w)
            except UnreachableError as exc:
                raise UnreachableError(f"step {i + 1} ({instruction!r}): pick {np.round(pick_w, 3).tolist()}"
                                       f" -> place {np.round(place_w, 3).tolist()} m (world): {exc}") from None
            timings["robot_s"] += time.perf_counter() - t
            t = time.perf_counter()
            result = pick_place(cloth, pick_w[:2], path=tool_path_world(traj), return_frames=True)
        else:
            result = pick_place(cloth, pick_w[:2], place_w[:2], return_frames=True)
        timings["sim_s"] += time.perf_counter() - t
        frames = result.pop("frames", None)
        steps.append({"instruction": instruction, "rgb": rgb, "depth": depth, "mask": seg["mask"],
                      "box": seg["box"], "heat_pick": out.get("heat_pick"), "heat_place": out.get("heat_place"),
                      "pick_px": tuple(pick_px.tolist()), "place_px": tuple(place_px.tolist()),
                      "pick_world": pick_w, "place_world": place_w, "pick_base": pick_b,
                      "place_base": place_b, "trajectory": traj, "result": result, "frames": frames,
                      "state": copy_cloth(cloth)})
    source = command if speech is None or speech.audio is None else speech.audio
    ep = Episode(input=source, transcript=command, plan=subtasks, garment=kind,
                 seed=int(seed), task=task, policy=policy_name, initial=initial, final=copy_cloth(cloth),
                 steps=steps, timings=timings, size=int(size),
                 heard=None if speech is None else speech.heard, speech=None if speech is None else speech.record(),
                 notes=notes)
    t = time.perf_counter()
    ep.oracle_states, ep.metrics = score_against_oracle(ep, expert_steps)
    timings["oracle_s"] = time.perf_counter() - t
    timings["total_s"] = time.perf_counter() - t0
    return ep


def score_against_oracle(ep: Episode, steps: tuple[SubTask, ...] | None = None) -> tuple[list, dict]:
    """The protocol's metrics (section IV-B) of an episode: the expert executes the same sub-tasks
    (`steps`, default: those of ep.plan) from ep.initial; per step MPD (m) and mask IoU of the
    system's state vs the expert's after that step; episode success = final MPD < SUCCESS_MPD_M."""
    steps = plan_steps(ep.plan, ep.garment)[1] if steps is None else steps
    states = run_oracle(Task("plan", ep.garment, "the episode's plan", steps), cloth=ep.initial)
    per_step = []
    for i, step in enumerate(ep.steps):
        d = mpd(step["state"].pos, states[i + 1].pos)
        iou = mask_iou(cloth_mask(step["state"], ep.size), cloth_mask(states[i + 1], ep.size))
        per_step.append({"step": i + 1, "mpd_m": d, "iou": iou, "success": d < SUCCESS_MPD_M})
    final = mpd(ep.final.pos, states[-1].pos)
    return states, {"steps": per_step, "final_mpd_m": final,
                    "final_iou": mask_iou(cloth_mask(ep.final, ep.size), cloth_mask(states[-1], ep.size)),
                    "success": final < SUCCESS_MPD_M, "threshold_m": SUCCESS_MPD_M}
