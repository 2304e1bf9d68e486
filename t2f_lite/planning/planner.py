"""The task planning module M_T (paper section III-B, algorithm 1 line 2; table IV in planner_eval.py).

A high-level command L_q ("Fold the T-shirt in thirds") and a short scene text become the sub-tasks
L = (l_1, ..., l_n) the perception module grounds, each in the primitive grammar
"Grasp the <part> of the <garment> and place it to the <part>" (one grasp / move-to-position / place).

- `build_prompt` (prompt.py): the chat messages (OpenAI format) with the in-context examples and the
  chain-of-thought instruction.
- `parse_plan`: sub-tasks out of free model text (numbered or bulleted lists, JSON, "Plan:" blocks,
  prose, code fences), each checked against the grammar and the garment's parts, synonyms normalised
  to the canonical instruction (language.instruction).
- `plan`: backend(messages) -> text, parsed; an invalid answer is sent back with the error stated
  (ICIL with self-correction), up to `retries` times, then a `PlanError` carrying the model's text.
- Backends are plain callables messages -> text: `rule_based` (rules.py, the offline default: a
  grammar of parts, directions and connectives, grammar.py), `llm.http_backend(...)` (any
  OpenAI-compatible server), or any Python function.
"""
from __future__ import annotations

import json
import re
from typing import Callable, Sequence

from t2f_lite.data import language
from t2f_lite.planning.grammar import detect_garment
from t2f_lite.planning.prompt import (  # noqa: F401
    COT,
    MAX_COMMAND_CHARS,
    MAX_SUBTASKS,
    OUTPUT_FORMAT,
    PRIMITIVES,
    REASONING,
    REFUSAL_PREFIX,
    ROLE,
    Messages,
    build_prompt,
    check_command,
    describe_scene,
    format_answer,
    garment_parts,
    task_subtasks,
)
from t2f_lite.planning.rules import rule_based
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names

Backend = Callable[[list], str]


class Plan(list):
    """The sub-task instructions of a plan (a list of str), with `.notes`: the choices the planner
    made where the command left them open ("folding from left to right"), one sentence each, from
    the answer's "Note:" lines; [] when the command said everything. A caller that acts on the plan
    (the demo) prints them before moving."""

    def __init__(self, subtasks: Sequence[str] = (), notes: Sequence[str] = ()):
        super().__init__(subtasks)
        self.notes = list(notes)


class PlanError(ValueError):
    """The planner could not produce a valid plan. `.model_text`: the model's (last) answer;
    `.refused`: True when the model declined the command (no retry helps then)."""

    def __init__(self, message: str, model_text: str = "", refused: bool = False):
        super().__init__(message)
        self.model_text = model_text
        self.refused = refused


# --------------------------------------------------------------------------------------------------
# the grammar of a sub-task, and the validator

def _template_grammar() -> tuple[list[str], list[str], list[str]]:
    """Grasp verbs, place verbs and place prepositions of every template in language.py, plus a few
    everyday ones a language model writes ("place it in the centre")."""
    grasp, place, prep = set(), set(), set()
    for t in language.SEEN_TEMPLATES + language.UNSEEN_TEMPLATES:
        head, tail = t.split(" and ", 1)
        grasp.add(head.split(" the ")[0].lower())
        m = re.match(r"(.+?) it (.+?) the \{place\}$", tail)
        if m:
            place.add(m.group(1).lower())
            prep.add(m.group(2).lower())
    grasp |= {"grasp", "grab", "pick up", "take"}
    place |= {"place", "put", "move", "lay", "bring"}
    prep |= {"to", "on", "onto", "at", "over", "into", "in", "on top of", "towards"}
    by_len = lambda s: sorted(s, key=lambda x: (-len(x), x))  # noqa: E731  (longest first)
    return by_len(grasp), by_len(place), by_len(prep)


GRASP_VERBS, PLACE_VERBS, PLACE_PREPS = _template_grammar()
GRAMMAR = "Grasp the <part> of the <garment> and place it to the <part>"


def _garment_of_phrase(phrase: str) -> str | None:
    w = language.words(phrase)
    for kind, v in language.GARMENT_WORDS.items():
        if any(w == language.words(p) for p in v["seen"] + v["unseen"]) or w == language.words(kind):
            return kind
    return None


def _part_of_phrase(phrase: str, garment: str) -> str | None:
    """The part a phrase names exactly (any seen or unseen phrasing, or the part's own name)."""
    w = language.words(phrase)
    for part in keypoint_names(garment):
        names = language.PARTS[part]["seen"] + language.PARTS[part]["unseen"] + (part.replace("_", " "),)
        if any(w == language.words(p) for p in names):
            return part
    return None


def _alt(options: Sequence[str]) -> str:
    return "|".join(re.escape(o) for o in options)


_PICK_RE = re.compile(rf"^(?:{_alt(GRASP_VERBS)}) the (?P<rest>.+)$")
_PLACE_RE = re.compile(rf"^(?:{_alt(PLACE_VERBS)}) it (?:{_alt(PLACE_PREPS)}) (?:the )?(?P<place>.+)$")


def check_subtask(text: str, garment: str | None = None) -> tuple[str, str, str]:
    """Validate one sub-task against the primitive grammar and the garment's parts.

    Returns (pick part, place part, garment kind). Raises ValueError saying what is wrong and what
    is allowed. Any wording of the templates and any part / garment synonym of language.py is
    accepted; the whole text must match (nothing before or after it).
    """
    if not isinstance(text, str):
        raise ValueError(f"a sub-task must be a string, got {type(text).__name__}")
    t = " ".join(text.strip().strip(".;!").split()).lower().replace("\u2019", "'")
    if " and " not in t:
        raise ValueError(f"{text!r} has no 'and' between the pick phrase and the place phrase; "
                         f"expected '{GRAMMAR}'")
    head, tail = t.split(" and ", 1)
    m_pick, m_place = _PICK_RE.match(head), _PLACE_RE.match(tail)
    if m_pick is None or m_place is None:
        raise ValueError(f"{text!r} does not follow the grammar '{GRAMMAR}'")
    # "<pick> of the <garment>" or "<garment>'s <pick>"; try every split ("middle of the waist of ...")
    rest, found = m_pick.group("rest"), []
    pieces = rest.split(" of the ")
    for i in range(1, len(pieces)):
        found.append((" of the ".join(pieces[:i]), " of the ".join(pieces[i:])))
    if "'s " in rest:
        g, p = rest.split("'s ", 1)
        found.append((p, g))
    kinds = [(p, _garment_of_phrase(g), g) for p, g in found]
    kinds = [(p, k, g) for p, k, g in kinds if k is not None]
    if not kinds:
        known = ", ".join(language.canonical_garment(k) for k in language.GARMENT_WORDS)
        raise ValueError(f"{text!r} names no known garment (expected '{GRAMMAR}' with the garment one "
                         f"of: {known})")
    pick_phrase, kind, _ = kinds[0]
    if garment is not None and kind != garment:
        raise ValueError(f"{text!r} is about a {language.canonical_garment(kind)}, but the garment "
                         f"is a {language.canonical_garment(garment)}")
    allowed = ", ".join(garment_parts(kind))
    pick = _part_of_phrase(pick_phrase, kind)
    place = _part_of_phrase(m_place.group("place"), kind)
    for phrase, part, what in ((pick_phrase, pick, "pick"), (m_place.group("place"), place, "place")):
        if part is None:
            raise ValueError(f"the {what} part {phrase!r} in {text!r} is not a part of the "
                             f"{language.canonical_garment(kind)}; allowed parts: {allowed}")
    if pick == place:
        raise ValueError(f"{text!r} picks and places the same part ({language.canonical_part(pick)})")
    # the perception module reads instructions with language.parse_instruction: it must agree
    if language.parse_instruction(text, kind) != (pick, place):
        raise ValueError(f"{text!r} is ambiguous: the pick or place phrase names more than one part")
    return pick, place, kind


# --------------------------------------------------------------------------------------------------
# extracting sub-tasks from free text

_FENCE_RE = re.compile(r"```[a-zA-Z0-9_-]*\s*\n?(.*?)```", re.S)
_MARKER_RE = re.compile(r"^[ \t#>*_]*(?:final[ \t]+|the[ \t]+)?(?:plan|sub-?tasks|steps)[ \t*_]*:[ \t*_]*(.*)$",
                        re.I | re.M)
_ITEM_RE = re.compile(r"^\s*(?:\d+\s*[.):]|[-*\u2022+]|step\s+\d+\s*[.):]?)\s+(.*\S)\s*$", re.I)
_NOTE_RE = re.compile(r"^[ \t]*[*_]*(?:note|chosen|assumption)[*_]*\s*:\s*(.*\S)\s*$", re.I | re.M)
_REFUSAL_RE = re.compile(r"^[ \t]*[*_]*(?:CANNOT|REFUSE[D]?)[*_]*\s*:\s*(.*)$", re.I | re.M)
_LEAD_RE = re.compile(r"^(?:(?:first|then|next|after that|afterwards|finally|lastly|and then|now|"
                      r"second|third|fourth)\s*,?\s+)+", re.I)
_VERB_RE = re.compile(rf"\b(?:{_alt(GRASP_VERBS)})\b", re.I)
_JSON_KEYS = ("plan", "subtasks", "sub_tasks", "sub-tasks", "steps", "instructions")
_ITEM_KEYS = ("instruction", "subtask", "sub_task", "sub-task", "step", "text", "action")


def _clean_item(s: str) -> str:
    s = s.strip().replace("**", "").replace("`", "")
    s = re.sub(r"^\s*(?:sub-?task|step)\s*\d*\s*[:.)-]\s*", "", s, flags=re.I)
    s = _LEAD_RE.sub("", s.strip())
    return s.strip().strip("\"'\u201c\u201d").strip().rstrip(".;,").strip()


def _first_value(obj: dict, keys: Sequence[str], kind: type):
    """obj's value of the first of `keys` (any case) that holds a `kind`, or None."""
    lower = {k.lower(): v for k, v in obj.items() if isinstance(k, str)}
    return next((lower[k] for k in keys if isinstance(lower.get(k), kind)), None)


def _json_items(text: str) -> list | None:
    """A plan in JSON (array of strings or objects, or an object with a 'plan'-like key), or None."""
    candidates = [m.group(1) for m in _FENCE_RE.finditer(text)] + [text]
    for open_, close in (("[", "]"), ("{", "}")):
        i, j = text.find(open_), text.rfind(close)
        if 0 <= i < j:
            candidates.append(text[i:j + 1])
    for c in candidates:
        try:
            obj = json.loads(c)
        except (ValueError, RecursionError):
            continue
        if isinstance(obj, dict):
            obj = _first_value(obj, _JSON_KEYS, list)
        if isinstance(obj, list) and obj:
            items = []
            for it in obj:
                if isinstance(it, dict):
                    it = _first_value(it, _ITEM_KEYS, str) or it
                items.append(it if isinstance(it, str) else json.dumps(it)[:200])
            return items
    return None


def extract_subtasks(text: str) -> list[str]:
    """The candidate sub-task lines of free model text (not yet validated).

    Order of preference: JSON; the items after the last "Plan:" marker (list items, or its lines);
    list items that start with a grasp verb; sentences that start with one.
    """
    items = _json_items(text)
    if items is not None:
        return items
    body = _FENCE_RE.sub(lambda m: m.group(1), text)
    markers = list(_MARKER_RE.finditer(body))
    if markers:
        last = markers[-1]
        region = (last.group(1) + "\n" + body[last.end():]).splitlines()
        listed = [m.group(1) for m in map(_ITEM_RE.match, region) if m]
        lines = listed or [ln for ln in region if ln.strip()]
        return [_clean_item(s) for s in lines if _clean_item(s)]
    listed = [_clean_item(m.group(1)) for m in map(_ITEM_RE.match, body.splitlines()) if m]
    listed = [s for s in listed if _VERB_RE.match(s)]
    if listed:
        return listed
    sentences = [_clean_item(s) for s in re.split(r"(?<=[.;!?])\s+|\n+", body)]
    return [s for s in sentences if _VERB_RE.match(s) and re.search(r"\band\b", s, re.I)]


def parse_plan(text: str, garment: str | None = None) -> Plan:
    """Section III-B: the sub-tasks of a model's answer, validated and normalised.

    Every extracted sub-task must follow the primitive grammar and name parts of the garment
    (`garment`, or the one the sub-tasks name, the same in all); each is returned as the canonical
    instruction language.instruction(pick, place, garment), in a Plan whose .notes are the answer's
    "Note: ..." lines (before its plan). Raises PlanError (carrying the text):
    a refusal ("CANNOT: ..."), no sub-tasks, too many, or the first invalid one and why.
    """
    if not isinstance(text, str):
        raise PlanError(f"the model's answer must be text, got {type(text).__name__}", model_text=repr(text))
    if garment is not None and garment not in GARMENT_KINDS:
        raise ValueError(f"unknown garment {garment!r}; known garments: {', '.join(GARMENT_KINDS)}")
    refusal = _REFUSAL_RE.search(text)
    if refusal:
        raise PlanError(f"the planner declined the command: {refusal.group(1).strip()}",
                        model_text=text, refused=True)
    items = extract_subtasks(text)
    if not items:
        raise PlanError("no sub-tasks found in the answer: expected a 'Plan:' block of numbered lines "
                        f"'{GRAMMAR}' (or a JSON array of them)", model_text=text)
    if len(items) > MAX_SUBTASKS:
        raise PlanError(f"the answer has {len(items)} sub-tasks; a plan has at most {MAX_SUBTASKS}",
                        model_text=text)
    out, kind = [], garment
    for i, item in enumerate(items, 1):
        try:
            pick, place, kind = check_subtask(item, kind)
        except ValueError as exc:
            raise PlanError(f"sub-task {i} is not valid: {exc}", model_text=text) from None
        out.append(language.instruction(pick, place, kind))
    plan_at = list(_MARKER_RE.finditer(text))
    head = text[:plan_at[-1].start()] if plan_at else text
    return Plan(out, [m.group(1).strip() for m in _NOTE_RE.finditer(head)])


# --------------------------------------------------------------------------------------------------
# planning with retries

def plan(command: str, scene: str | None = None, backend: Backend | None = None,
         retries: int = 2) -> Plan:
    """Algorithm 1, line 2: L = M_T(p, L_q). The canonical sub-task instructions of a command, a
    Plan (a list of str) whose .notes say the choices made where the command left one open.

    backend(messages) -> text (default: rule_based). An answer that fails parse_plan is sent back to
    the model with the error stated (an assistant + a user message), at most `retries` times; then
    PlanError carries the model's last text. A refusal raises PlanError at once.
    """
    if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
        raise ValueError(f"retries must be a non-negative integer, got {retries!r}")
    backend = rule_based if backend is None else backend
    if not callable(backend):
        raise TypeError(f"backend must be a callable messages -> text, got {type(backend).__name__}")
    messages = build_prompt(command, scene)
    command = check_command(command)
    garment = detect_garment(command) or (detect_garment(scene) if scene else None)
    last = None
    for attempt in range(retries + 1):
        text = backend([dict(m) for m in messages])
        if not isinstance(text, str):
            raise TypeError(f"the backend must return a string, got {type(text).__name__}")
        try:
            return parse_plan(text, garment)
        except PlanError as exc:
            if exc.refused:
                raise
            last = exc
        messages += [{"role": "assistant", "content": text},
                     {"role": "user", "content": f"That answer cannot be executed: {last}. Answer again "
                      f"in the required format (Reasoning:, then Plan: with one numbered line per "
                      f"sub-task, each exactly '{GRAMMAR}', using only the listed part names).\n"
                      f"Command: {command}"}]
    raise PlanError(f"no valid plan for {command!r} after {retries + 1} answer(s); last problem: {last}",
                    model_text=last.model_text)
