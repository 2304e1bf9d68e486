"""Planning success, table IV of the paper in miniature, graded in simulation instead of by hand.

A plan for a task is correct when the oracle grounding of its sub-tasks (each parsed back to
tasks.SubTask(pick, place) with gamma 1), executed by the expert in the simulator from the task's
initial state (make_garment(task garment, seed)), ends within SUCCESS_MPD_M (metrics.mpd, 0.0125 m)
of the task's reference final state (tasks.run_oracle(task)). Any plan that folds the cloth into the
same shape passes; a plan for the wrong garment, a PlanError, or a different fold fails.

Splits: "seen" and "unseen", the five tasks' phrasings (language.COMMANDS), scored per task; and
"open", the project's list of open commands (open_commands.jsonl beside this file: single folds,
directions, plural parts, sequences and commands to refuse, each with its intended plan, written as
a student would say them). An open command counts when its plan, run by the expert from
make_garment(garment, seed), ends within SUCCESS_MPD_M of the intended plan run the same way
(equivalent plans count), or, for a command to refuse, when the planner raises PlanError. Its score
is given per kind, per garment ("none" for the commands that name no garment we have) and "avg", the
share of all open commands.

"everyday": everyday_commands.jsonl beside this file, short commands as a person says them to a
folding robot ("Fold the towel into a triangle", "Fold the trousers in half", "Fold the towel into
thirds"), written from what a person means before the planner was taught to read them, each with the
plan meant, the plans the person would also accept (where any sensible choice will do), whether the
plan must say its choice (a note), or the word a refusal's reason must name. A plan counts when the
expert executing it ends within SUCCESS_MPD_M of the plan meant or of an accepted one (and says its
choice where asked); a refusal counts when it names the reason. Scored per kind, per garment, "avg".

    python -m t2f_lite eval-planner --json                    # seen, unseen, open, everyday, rule-based
    python -m t2f_lite eval-planner --backend http --json     # any OpenAI-compatible server (llm.py)
    python -m t2f_lite eval-planner --commands cmds.jsonl     # JSON lines {"command": .., "task": "DSF"}
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, Sequence

from t2f_lite.data import language
from t2f_lite.data.tasks import TASKS, SubTask, Task, check_task, run_oracle
from t2f_lite.planning.planner import Backend, PlanError, plan, rule_based
from t2f_lite.sim.cloth import make_garment, particle_positions
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names
from t2f_lite.sim.metrics import SUCCESS_MPD_M, mpd


def ground(subtasks: Sequence[str], garment: str) -> tuple[SubTask, ...]:
    """The oracle grounding of a plan: each sub-task instruction -> SubTask(pick, place, gamma=1)."""
    return tuple(SubTask(*language.parse_instruction(s, garment), 1.0) for s in subtasks)


_REFERENCE: dict = {}


def reference_final(task: str, seed: int = 0):
    """(N, 2) particle positions of the task's reference final state run_oracle(task, seed) (cached)."""
    key = (task, int(seed))
    if key not in _REFERENCE:
        _REFERENCE[key] = particle_positions(run_oracle(task, seed=seed)[-1])
    return _REFERENCE[key]


def verify_plan(subtasks: Sequence[str], task: str, seed: int = 0) -> dict:
    """Run a plan's grounding from the task's initial state; compare with the reference final state.

    Returns {"ok": bool, "mpd": metres or None, "error": "" or why it could not run}.
    """
    t = check_task(task)
    if not subtasks:
        return {"ok": False, "mpd": None, "error": "empty plan"}
    try:
        steps = ground(subtasks, t.garment)
    except ValueError as exc:  # another garment's parts, or not a sub-task at all
        return {"ok": False, "mpd": None, "error": f"cannot ground the plan on a {t.garment}: {exc}"}
    final = run_oracle(t, cloth=make_garment(t.garment, seed), steps=steps)[-1]
    d = mpd(particle_positions(final), reference_final(task, seed))
    return {"ok": bool(d < SUCCESS_MPD_M), "mpd": d, "error": ""}


def grade_commands(pairs: Iterable[tuple[str, str]], backend: Backend | None = None,
                   seeds: Sequence[int] = (0,)) -> list[dict]:
    """One record per (task, command, seed): {"task", "command", "seed", "plan", "ok", "mpd", "error"}.

    The plan is made once per command; the simulation runs once per distinct (task, plan, seed).
    """
    backend = rule_based if backend is None else backend
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    cache: dict = {}
    records = []
    for task, command in pairs:
        check_task(task)
        try:
            subtasks, error = plan(command, backend=backend), ""
        except PlanError as exc:
            subtasks, error = None, f"PlanError: {exc}"
        for seed in seeds:
            if subtasks is None:
                result = {"ok": False, "mpd": None, "error": error}
            else:
                key = (task, tuple(subtasks), seed)
                if key not in cache:
                    cache[key] = verify_plan(subtasks, task, seed)
                result = cache[key]
            records.append({"task": task, "command": command, "seed": seed, "plan": subtasks, **result})
    return records


def success_table(records: Sequence[dict]) -> dict:
    """Per-task planning success in percent, plus "avg" (the mean over the tasks present)."""
    table = {}
    for task in TASKS:
        rows = [r for r in records if r["task"] == task]
        if rows:
            table[task] = 100.0 * sum(r["ok"] for r in rows) / len(rows)
    if table:
        table["avg"] = sum(table.values()) / len(table)
    return {k: round(v, 2) for k, v in table.items()}


def evaluate_planner(backend: Backend | None = None, commands: Sequence | None = None,
                     seeds: Sequence[int] = (0,)) -> dict:
    """Table IV in miniature: planning success (percent) per task, verified in simulation.

    commands None: the project's own phrasings, {"seen": {"DSF": .., ..., "avg": ..}, "unseen": {...}}
    (language.COMMANDS), "open": the open commands (open_table) and "everyday": the everyday
    commands (everyday_table). commands given: (task, command)
    pairs or {"command", "task"} dicts -> {"all": {...}}.
    """
    if commands is None:
        result = {split: success_table(grade_commands(language.commands(split), backend, seeds))
                  for split in ("seen", "unseen")}
        result["open"] = open_table(grade_open(read_open_commands(), backend, seeds))
        result["everyday"] = everyday_table(grade_everyday(read_everyday_commands(), backend, seeds))
        return result
    return {"all": success_table(grade_commands(_pairs(commands), backend, seeds))}


def _pairs(commands: Sequence) -> list[tuple[str, str]]:
    out = []
    for i, c in enumerate(commands):
        if isinstance(c, dict):
            c = (c.get("task"), c.get("command"))
        if not (isinstance(c, (tuple, list)) and len(c) == 2 and isinstance(c[0], str)
                and isinstance(c[1], str) and c[1].strip()):
            raise ValueError(f"command {i} must be a (task, command) pair or a {{'command', 'task'}} "
                             f"dict, got {c!r}")
        check_task(c[0])
        out.append((c[0], c[1]))
    if not out:
        raise ValueError("no commands to evaluate")
    return out


def json_lines(path: str | Path, what: str, expected: str = ""):
    """(where, object) of each non-blank line of a JSON-lines file; where = "<path>, line <n>". A
    missing file or a line that is not JSON raises ValueError naming `what`, the file and the line
    (`expected` is added to the message)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file not found: {path}")
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        where = f"{path}, line {n}"
        try:
            obj = json.loads(line)
        except ValueError as exc:
            raise ValueError(f"{where}: not JSON ({exc.msg}){expected}") from None
        yield where, obj


def read_commands(path: str | Path) -> list[tuple[str, str]]:
    """(task, command) pairs of a JSON-lines file of {"command": ..., "task": "DSF"} objects.

    Blank lines are skipped; a bad line raises ValueError naming the file and the line number.
    """
    pairs = []
    for where, obj in json_lines(path, "commands", '; expected {"command": "...", "task": "DSF"}'):
        if not isinstance(obj, dict):
            raise ValueError(f"{where}: expected a JSON object {{\"command\": ..., \"task\": ...}}, got "
                             f"{type(obj).__name__}")
        command, task = obj.get("command"), obj.get("task")
        if not isinstance(command, str) or not command.strip():
            raise ValueError(f"{where}: \"command\" must be a non-empty string, got {command!r}")
        if task not in TASKS:
            raise ValueError(f"{where}: \"task\" must be one of {', '.join(TASKS)}, got {task!r}")
        pairs.append((task, command))
    if not pairs:
        raise ValueError(f"{path} holds no commands (one JSON object per line expected)")
    return pairs


def _table(rows: dict, cols: list[str], first: str) -> list[str]:
    lines = [f"| {first} | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for name, row in rows.items():
        lines.append(f"| {name} | " + " | ".join(f"{row[c]:.1f}" if c in row else "-" for c in cols) + " |")
    return lines


def markdown(result: dict) -> str:
    """The result of evaluate_planner as markdown tables of at most 8 columns: the task splits
    (columns: tasks + avg), then the open and the everyday split's, each in two tables (their kinds;
    the garments and avg)."""
    tasks = {k: v for k, v in result.items() if k not in ("open", "everyday")}
    cols = [t for t in [*TASKS, "avg"] if any(t in row for row in tasks.values())]
    lines = _table(tasks, cols, "split") if tasks else []
    for split, kinds in (("open", OPEN_KINDS), ("everyday", EVERYDAY_KINDS)):
        if split in result:
            row = result[split]
            for part in (kinds, (*GARMENT_KINDS, "none", "avg")):
                cols = [c for c in part if c in row]
                if cols:
                    lines += ([""] if lines else []) + _table({split: row}, cols, "split")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# the open split

OPEN_COMMANDS = Path(__file__).with_name("open_commands.jsonl")
OPEN_KINDS = ("single", "direction", "plural", "sequence", "refuse")


def _check_steps(steps: object, garment: str, where: str) -> list[tuple[str, str]]:
    if not isinstance(steps, list) or not steps:
        raise ValueError(f"{where}: a plan is a non-empty list of [pick, place] pairs, got {steps!r}")
    out = []
    for s in steps:
        if not (isinstance(s, list) and len(s) == 2 and all(p in keypoint_names(garment) for p in s)):
            raise ValueError(f"{where}: {s!r} is not a [pick, place] pair of parts of a {garment} "
                             f"({', '.join(keypoint_names(garment))})")
        out.append((s[0], s[1]))
    return out


def check_command_row(where: str, row: object, kinds: Sequence[str]) -> None:
    """A ValueError naming the file and line (`where`) unless row is an object with a non-empty
    "command", a "kind" of kinds and a "garment" of GARMENT_KINDS or null."""
    if not isinstance(row, dict) or not isinstance(row.get("command"), str) or not row["command"].strip():
        raise ValueError(f"{where}: expected an object with a non-empty \"command\"")
    if row.get("kind") not in kinds:
        raise ValueError(f"{where}: \"kind\" must be one of {', '.join(kinds)}, got {row.get('kind')!r}")
    if row.get("garment") is not None and row["garment"] not in GARMENT_KINDS:
        raise ValueError(f"{where}: \"garment\" must be one of {', '.join(GARMENT_KINDS)} or null")


def read_open_commands(path: str | Path = OPEN_COMMANDS) -> list[dict]:
    """The open commands of a JSON-lines file (default: the project's list, OPEN_COMMANDS).

    Each line: {"command": str, "garment": "towel" | "tshirt" | "trousers" | null, "kind": one of
    OPEN_KINDS, "plan": [[pick, place], ...] (the intended plan) or null (refuse it), optional
    "equivalent": other plans with the same final state, "why", "note", "task"}. Raises ValueError
    naming the file and line of the first bad entry."""
    rows = []
    for where, row in json_lines(path, "open commands"):
        check_command_row(where, row, OPEN_KINDS)
        if row.get("plan") is not None:
            if row.get("garment") is None:
                raise ValueError(f"{where}: a command with a plan needs its \"garment\"")
            row["plan"] = _check_steps(row["plan"], row["garment"], where)
            row["equivalent"] = [_check_steps(e, row["garment"], where) for e in row.get("equivalent", [])]
        rows.append(row)
    if not rows:
        raise ValueError(f"{path} holds no open commands")
    return rows


_FINAL: dict = {}


def final_state(garment: str, steps: Sequence[tuple[str, str]], seed: int = 0):
    """(N, 2) particle positions after the expert runs (pick, place) steps (gamma 1) from
    make_garment(garment, seed); cached."""
    key = (garment, tuple(steps), int(seed))
    if key not in _FINAL:
        task = Task("open", garment, "open command", ())
        states = run_oracle(task, cloth=make_garment(garment, seed),
                            steps=tuple(SubTask(p, q, 1.0) for p, q in steps))
        _FINAL[key] = particle_positions(states[-1])
    return _FINAL[key]


def grade_open(rows: Sequence[dict], backend: Backend | None = None, seeds: Sequence[int] = (0,)) -> list[dict]:
    """One record per (open command, seed): {"command", "kind", "garment", "seed", "plan", "ok",
    "mpd", "error"}. A command with an intended plan is ok when the plan made for it ends within
    SUCCESS_MPD_M of the intended plan's final state; a command to refuse is ok on a PlanError."""
    backend = rule_based if backend is None else backend
    records = []
    for row in rows:
        try:
            subtasks, error = plan(row["command"], backend=backend), ""
        except PlanError as exc:
            subtasks, error = None, f"PlanError: {exc}"
        for seed in seeds:
            rec = {"command": row["command"], "kind": row["kind"], "garment": row.get("garment"),
                   "seed": int(seed), "plan": subtasks, "ok": False, "mpd": None, "error": error}
            if row.get("plan") is None:
                rec["ok"] = subtasks is None
                rec["error"] = "" if subtasks is None else "planned a command that should be refused"
            elif subtasks is not None:
                try:
                    steps = [(s.pick, s.place) for s in ground(subtasks, row["garment"])]
                except ValueError as exc:
                    rec["error"] = f"cannot ground the plan on a {row['garment']}: {exc}"
                else:
                    d = mpd(final_state(row["garment"], steps, seed), final_state(row["garment"], row["plan"], seed))
                    rec.update(ok=bool(d < SUCCESS_MPD_M), mpd=d)
            records.append(rec)
    return records


def split_table(records: Sequence[dict], kinds: Sequence[str]) -> dict:
    """Success in percent per kind (kinds), per garment ("none": no garment we have) and "avg" over
    all records of a split."""
    table = {}
    groups = [(k, lambda r, k=k: r["kind"] == k) for k in kinds]
    groups += [(g, lambda r, g=g: r["garment"] == g) for g in GARMENT_KINDS]
    groups += [("none", lambda r: r["garment"] is None), ("avg", lambda r: True)]
    for name, member in groups:
        rows = [r for r in records if member(r)]
        if rows:
            table[name] = round(100.0 * sum(r["ok"] for r in rows) / len(rows), 2)
    return table


def open_table(records: Sequence[dict]) -> dict:
    """Open-split success in percent per kind (OPEN_KINDS), per garment and "avg" (split_table)."""
    return split_table(records, OPEN_KINDS)




# --------------------------------------------------------------------------------------------------
# the everyday split

EVERYDAY_COMMANDS = Path(__file__).with_name("everyday_commands.jsonl")
EVERYDAY_KINDS = ("one", "two", "direction", "part", "task", "default", "refuse")


def read_everyday_commands(path: str | Path = EVERYDAY_COMMANDS) -> list[dict]:
    """The everyday commands of a JSON-lines file (default: the project's list, EVERYDAY_COMMANDS):
    short commands as a person says them to a folding robot, each with what the person means.

    Each line: {"command": str, "garment": "towel" | "tshirt" | "trousers" | null, "kind": one of
    EVERYDAY_KINDS, "plan": [[pick, place], ...] (the plan meant) or null (refuse it), optional
    "accept": other plans the person would accept as well (a sensible choice among several),
    "note": true when the plan must say the choice it made (Plan.notes), "names": a word the
    refusal's reason must contain, "why"}. Raises ValueError naming the file and line of the first
    bad entry."""
    rows = []
    for where, row in json_lines(path, "everyday commands"):
        check_command_row(where, row, EVERYDAY_KINDS)
        if (row.get("plan") is None) != (row["kind"] == "refuse"):
            raise ValueError(f"{where}: a command of kind \"refuse\" has \"plan\": null, any other a plan")
        if row.get("plan") is not None:
            if row.get("garment") is None:
                raise ValueError(f"{where}: a command with a plan needs its \"garment\"")
            row["plan"] = _check_steps(row["plan"], row["garment"], where)
            row["accept"] = [_check_steps(a, row["garment"], where) for a in row.get("accept", [])]
        elif not isinstance(row.get("names"), str) or not row["names"].strip():
            raise ValueError(f"{where}: a command to refuse needs \"names\", a word its reason must contain")
        rows.append(row)
    if not rows:
        raise ValueError(f"{path} holds no everyday commands")
    return rows


def grade_everyday(rows: Sequence[dict], backend: Backend | None = None, seeds: Sequence[int] = (0,)) -> list[dict]:
    """One record per (everyday command, seed): {"command", "kind", "garment", "seed", "plan",
    "notes", "ok", "mpd", "error"}. A command with a plan is ok when the plan made for it, run by
    the expert from make_garment(garment, seed), ends within SUCCESS_MPD_M of the plan meant or of
    one the person would accept (mpd: the nearest), and, where the row asks for it, the plan says
    the choice it made (a note); a command to refuse is ok when the planner refuses it with a reason
    that names row["names"]."""
    backend = rule_based if backend is None else backend
    records = []
    for row in rows:
        try:
            subtasks, error = plan(row["command"], backend=backend), ""
        except PlanError as exc:
            subtasks, error = None, str(exc)
        notes = list(getattr(subtasks, "notes", []))
        for seed in seeds:
            rec = {"command": row["command"], "kind": row["kind"], "garment": row.get("garment"),
                   "seed": int(seed), "plan": subtasks, "notes": notes, "ok": False, "mpd": None,
                   "error": error}
            if row.get("plan") is None:
                named = subtasks is None and row["names"].lower() in error.lower()
                rec["ok"] = named
                rec["error"] = ("" if named else "planned a command that should be refused" if subtasks
                                else f"the refusal does not name {row['names']!r}: {error}")
            elif subtasks is not None:
                try:
                    steps = [(s.pick, s.place) for s in ground(subtasks, row["garment"])]
                except ValueError as exc:
                    rec["error"] = f"cannot ground the plan on a {row['garment']}: {exc}"
                else:
                    made = final_state(row["garment"], steps, seed)
                    d = min(mpd(made, final_state(row["garment"], p, seed)) for p in [row["plan"], *row["accept"]])
                    noted = bool(notes) or not row.get("note")
                    rec.update(ok=bool(d < SUCCESS_MPD_M) and noted, mpd=d,
                               error="" if noted else "the plan does not say the choice it made (no note)")
            records.append(rec)
    return records


def everyday_table(records: Sequence[dict]) -> dict:
    """Everyday-split success in percent per kind (EVERYDAY_KINDS), per garment and "avg" (split_table)."""
    return split_table(records, EVERYDAY_KINDS)