"""The offline planner backend (paper section III-B): rules, not a language model, turn a command into
sub-tasks, answered in the prompt's format (prompt.format_answer) so that planner.parse_plan reads
them like any model's answer.

    command -> clauses and chunks (grammar.py) -> folds (parse_clause)
            -> (pick, place) steps on the garment (compose) -> "Reasoning: ...\\nNote: ...\\nPlan:\\n1. ..."

- A clause that names parts ("fold the left sleeve to the centre", "both legs up to the waist") or a
  direction ("in half from left to right", "right over left", "in half from the top") is planned
  from what it says. Figure 2: a fold of one side onto the other on a garment with no point at the
  middle of that side (trousers) moves the side's two ends, the waist and then the leg (`_ends`). A
  towel's fold in half grasps the corner of the moving side, as the double straight fold does,
  where the planner's picture shows that it folds the same as the side's middle
  (`layout.same_fold`), and an edge's middle folded elsewhere is grasped at a corner of that edge
  moved as far (`_corner_grasps`): the corners are the parts the towel's tasks grasp.
- Parts an earlier fold laid on each other are one stack (layout.py: the simulator's fold on a
  picture of the garment): a later fold of them all is one step at the part beneath ("the left leg
  onto the right leg, then the legs up to the waist" is the trousers fold; "them" after "the left leg
  onto the right leg" is both legs), and a part the same fold has already laid on its place is not
  folded again ("the right corners to the left" is one fold); each said in a note (`unstack`).
- A command none of whose clauses names a part describes a whole fold (`read_whole`, `plan_whole`):
  - count words decide how many folds: "a triangle", "diagonally", "in half", "once" are one;
    "twice", "quarters", "a small triangle", "again" (or a second clause) are two;
  - a task's name ("the T-shirt fold") or a phrasing only that task fits ("fold the trousers",
    "into quarters", "a small triangle") gives the task library's plan, as for every phrasing of
    language.COMMANDS;
  - where a person would accept any sensible choice the rules make one and say it in a note
    (Plan.notes): "in half" with no direction folds a towel or trousers from left to right and a
    T-shirt from bottom to top (DEFAULT_HALF); one diagonal fold takes the top left corner onto the
    bottom right; "Fold the towel" folds it in half twice; a sleeve folded with no place goes in.
  - thirds: a third lies between named parts, and a sub-task places a part onto a named part (gamma 1
    in the primitive grammar), so a towel or trousers in thirds is refused as unsupported; a T-shirt
    "in thirds" is the T-shirt fold (its sides folded in, then up).
- A clause that names no part among clauses that do ("..., and then fold them again") takes the
  next step of the one task whose plan starts with the steps named; else a fold in half ("then in
  half again") folds across the fold in half before it (or lengthwise / crosswise as said), and
  "leg over leg" of trousers lays the left leg on the right, each said in a note; otherwise it is
  refused. A clause with no verb and no pick ("then up to the waist") moves what the fold before it
  moved, with the part it went onto; "it" with a place and nothing folded before ("fold it up to the
  collar") is the garment's side across from that place.
- A fold said with no place takes the place of the fold before it, mirrored for the twin of its
  part when that place lies on the first part's side ("the left hem up to the left knee, then the
  same with the right hem": the right knee), or else the place of the next fold when that one,
  said without a verb, folds the same kind of part ("the upper corners and then the lower corners
  to the centre").
- Refused, with the reason and what is allowed ("CANNOT: <why>. I can do: ..."): only what cannot
  be folded: a part the garment does not have, a garment there is none of, an action that is no
  fold, a shape no fold makes ("a swan"), a diagonal fold of a T-shirt or trousers, thirds, more
  than two folds of one kind, nothing to fold, the same part as pick and place. A command that names
  parts is never replaced by a canned plan.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from itertools import groupby
from typing import NamedTuple, Sequence

from t2f_lite.data import language
from t2f_lite.data.tasks import TASKS
from t2f_lite.planning import grammar, layout
from t2f_lite.planning.grammar import Part, PartError
from t2f_lite.planning.prompt import MAX_SUBTASKS, REASONING, REFUSAL_PREFIX, Messages, format_answer
from t2f_lite.sim.cloth import keypoint_xy
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names

CAN_DO = ("fold any named part onto another ('fold the left sleeve of the T-shirt to the centre', "
          "'bring both legs of the trousers up to the waist'), fold in half in a direction ('fold the "
          "towel in half from left to right'), one fold after another ('..., then ...'), and the "
          "tasks: " + "; ".join(f"{t.title} of the {language.canonical_garment(t.garment)} "
                                f"(e.g. '{language.COMMANDS[n]['seen'][0]}')" for n, t in TASKS.items()))


class Refusal(ValueError):
    """A command the rules cannot plan; the message says why."""


@dataclass
class Fold:
    """One fold as said: what moves (a Part, "ref" for it / them, or "across" for the garment's side
    across from the place, `_across_from`), where to (a Part, "other" for
    "the other one", or None), an adverb (in, up, down, over)."""

    pick: object
    place: object = None
    adverb: str | None = None
    them: bool = False  # pick "ref" said as "them" / "they"
    along: object = None  # a Part moved with pick: what "them" adds after "the left leg onto the right leg"
    like: object = None  # the Fold whose place this one took, unsaid ("then do the same with the right hem")


@dataclass
class Clause:
    """A clause: the folds it names, and whether it asks for a fold without naming its parts."""

    text: str
    folds: list = field(default_factory=list)
    vague: bool = False
    verb: bool = False  # a verb said ("then the lower corners to the centre" has none)
    asks: bool = True  # says how to fold, or more than the garment: "Could you fold the tee?" does not


# --------------------------------------------------------------------------------------------------
# clauses -> folds

def parse_clause(words: Sequence[str]) -> Clause:
    """The folds a clause names: [verb] PART [of the GARMENT] [adverb] [prep PART], repeated
    ("the top edge down to the centre, the bottom edge up to the centre"); a part after a prep is where
    the fold before it goes, any other part starts a new fold ("from left to right": left to right).
    An adverb said between the verb (or the garment) and its part is the part's ("fold in the corners",
    "fold over the left sleeve", "fold the shirt up from the hem")."""
    out, expecting, previous, particle, verb = Clause(" ".join(words)), False, None, None, None
    kinds: set[str] = set()
    for c in grammar.chunks(words):
        if c.kind == "part" and expecting:
            out.folds[-1].place, expecting = c.value, False
        elif c.kind == "part" and previous == "prep" and not out.folds and not out.verb:  # "then up to the
            out.folds.append(Fold("ref", c.value, particle, them=True))  # waist": what was folded goes there
        elif c.kind in ("part", "ref"):
            out.folds.append(Fold(c.value) if c.kind == "part" else Fold("ref", them=c.value in ("them", "they")))
            out.folds[-1].adverb, particle = particle, None
        elif c.kind in ("adverb", "prep") and previous in ("verb", "garment") and not out.folds \
                and c.value in grammar.ADVERBS \
                and not (c.value == "up" and verb in _UP_VERBS):  # "pick up the left sleeve" moves no part up
            particle = grammar.ADVERBS[c.value]  # "tuck in the corners": "in" is the corners'
        elif c.kind == "prep":
            expecting = bool(out.folds) and out.folds[-1].place is None
        elif c.kind == "other" and expecting:
            out.folds[-1].place, expecting = "other", False
        elif c.kind == "adverb" and out.folds and out.folds[-1].place is None:
            out.folds[-1].adverb = c.value
        elif c.kind == "unknown" and (expecting or previous == "verb"):  # "the pocket": a part we lack
            unknown = Part((frozenset(),), c.value, False, None, c.value)
            if expecting:
                out.folds[-1].place, expecting = unknown, False
            else:
                out.folds.append(Fold(unknown))
        elif c.kind == "unknown" and previous == "prep":
            raise Refusal(f"'{c.value}' is not a part of a garment: I fold a garment's parts onto its "
                          f"other parts")
        elif c.kind in ("garment", "vague", "other"):
            expecting = False
        out.vague |= c.kind in ("verb", "half", "shape", "vague", "adverb", "garment")
        out.verb |= c.kind == "verb"
        verb = c.value if c.kind == "verb" else verb
        kinds.add(c.kind)
        previous = c.kind
    out.folds = [f for f in out.folds if f.pick != "ref" or f.place is not None or f.adverb]
    said = " ".join(words)
    for f in out.folds:  # "in half from the top", "fold it from the left": that side onto the other
        side = _side(f.pick)
        if side and f.place is None and f.adverb is None and re.search(
                rf"\b(?:from|(?:starting|beginning) (?:at|from|with)) (?:the )?{f.pick.text.removeprefix('the ')}\b"
                rf"(?! (?:to|onto|over|into)\b)", said):
            f.place = Part((frozenset({_ACROSS[side]}),), None, False, None, _ACROSS[side])
    out.vague = out.vague and not out.folds
    out.asks = (bool(out.folds) or "garment" not in kinds or not kinds <= {"verb", "garment", "ref", "word"}
                or _has(out.text, *(p for pats in SHAPES.values() for p in pats), *_TWO, *_AGAIN, *_LEG_ON_LEG))
    return out


_UP_VERBS = ("pick", "lift", "take", "grab", "get", "grasp")  # "pick up": a verb, not a fold up
_ACROSS = {"left": "right", "right": "left", "top": "bottom", "bottom": "top"}


def _check_words(command: str) -> None:
    """Refusals that do not depend on the garment: actions, other garments, several garments."""
    found = [c for cl in grammar.clauses(command) for c in grammar.chunks(cl)]
    for c in found:
        if c.kind == "action":
            raise Refusal(f"I can only fold garments, not {c.value} them")
    named = grammar.garments_named(command)
    alien = [c.value for c in found if c.kind == "alien"]
    if alien and not named:
        a = "" if alien[0].endswith("s") and not alien[0].endswith("ss") else "an " if alien[0][0] in "aeiou" else "a "
        raise Refusal(f"I cannot fold {a}{alien[0]}: I only know a towel, a T-shirt and trousers")
    if alien or len(named) > 1:
        raise Refusal("I fold one garment at a time")


# --------------------------------------------------------------------------------------------------
# folds -> steps on a garment

def _place(fold: Fold, pick: str, n_picks: int, index: int, garment: str) -> str:
    what = language.canonical_part(pick)
    if isinstance(fold.place, Part):
        places = grammar.resolve(fold.place, garment, pick=pick)
        if len(places) == 1 or len(places) == n_picks:
            return places[0] if len(places) == 1 else places[index]
        raise Refusal(f"'{fold.place.text}' names {len(places)} parts: the {what} goes to one of them")
    if fold.place == "other":
        found = grammar.twin(pick, garment)
    elif fold.adverb == "in":
        found = "centre"
    else:
        found = grammar.mirror(pick, garment, fold.adverb) if fold.adverb else None
    if found is None and fold.adverb:
        raise Refusal(f"'{fold.adverb}' does not say where the {what} goes: say where, e.g. 'to the centre'")
    if found is None:
        raise Refusal(f"the command does not say where the {what} goes: say where, e.g. 'to the centre'")
    return found


def _resolved_folds(clauses: list[Clause]) -> list[tuple[int, Fold]]:
    """(clause index, fold) of all clauses, with "it" / "them" and unsaid places filled in: "pick up
    the left sleeve and put it on the centre" is one fold; "then the right sleeve" goes where the fold
    before it went; "..., then bring it to the collar" moves what the fold before it moved."""
    out: list[tuple[int, Fold]] = []
    said_verb = [cl.verb for cl in clauses]
    for ci, cl in enumerate(clauses):
        for f in cl.folds:
            f = Fold(f.pick, f.place, f.adverb, f.them)
            if f.pick == "ref":
                if not out and isinstance(f.place, Part):  # "fold it up to the waist": the garment's far side
                    out.append((ci, Fold("across", f.place, f.adverb)))
                    continue
                if not out:
                    raise Refusal("'it' names no part here: say which part goes where")
                last = out[-1][1]
                if last.place is None and last.adverb is None:
                    last.place, last.adverb = f.place, f.adverb
                    continue
                # "them" after one part folded onto another: the two, now one stack (compose)
                pair = f.them and isinstance(last.place, Part) and not last.pick.plural and not last.place.plural
                f = Fold(last.pick, f.place, f.adverb, along=last.place if pair else None)
            out.append((ci, f))
    for i, (_, f) in enumerate(out):
        before = next((g for _, g in reversed(out[:i]) if g.place is not None or g.adverb), None)
        if f.place is None and f.adverb is None and before is not None:
            f.place, f.adverb, f.like = before.place, before.adverb, before
    for (_, f), (cj, g) in zip(out[::-1][1:], out[::-1]):  # "the upper corners and then the lower
        if f.place is None and f.adverb is None and not said_verb[cj] and isinstance(f.pick, Part) \
                and isinstance(g.pick, Part) and f.pick.noun is not None and f.pick.noun == g.pick.noun:
            f.place, f.adverb = g.place, g.adverb  # corners to the centre": both go there
    return out


def _refs_to_garment(clauses: list[Clause]) -> None:
    """"Fold it up" is about the garment (a whole task), not a part: "it" before any part is named,
    and "fold it up" with no place said after one ("fold the sleeves in, then fold it up")."""
    named = False
    for cl in clauses:
        keep = [f for f in cl.folds if f.pick != "ref" or f.place is not None or (named and f.adverb != "up")]
        named |= any(f.pick != "ref" for f in cl.folds)
        if len(keep) < len(cl.folds):
            cl.folds, cl.vague = keep, not keep


def _side(part: object, edge: bool = False) -> str | None:
    """The one side a bare side phrase names ("left", "the left half", "the left side"; with `edge`,
    "the left edge" too), else None."""
    if not isinstance(part, Part) or part.noun not in (None, "side", *(("edge",) if edge else ())) \
            or len(part.groups) != 1:
        return None
    return next(iter(part.groups[0])) if len(part.groups[0]) == 1 else None


def _ends(fold: Fold, garment: str) -> tuple[list[tuple[str, str]], bool] | None:
    """A fold of one side onto the other ("in half from left to right") as the side's ends, and
    whether the first is figure 2's companion; None where the fold moves the point at the middle of
    the side (COMPASS: the T-shirt's sleeve, its hem).

    - Trousers (figure 2): the left side runs from the left waist to the left leg's hem and has no
      point at its middle, so the fold moves both ends, top first: the left waist onto the right
      waist, then the left leg onto the right leg; both actions are kept.
    - A towel (its side or its edge, "the left edge onto the right edge"): the side's corners onto
      the corners across, as the double straight fold folds in half (its first step, the top left
      corner onto the bottom left, folds the top half down): the left corner first for a fold from
      the top or bottom, the top corner first for one from the left or right. The first corner's
      fold lays the second on its place, so `unstack` keeps the first (and grasps the corner
      beneath where an earlier fold stacked them)."""
    a, b = _side(fold.pick, garment == "towel"), _side(fold.place, garment == "towel")
    if not (a and b and ({a, b} == {"left", "right"} or {a, b} == {"top", "bottom"})):
        return None
    compass = grammar.COMPASS[garment]
    if garment == "towel":
        if a in ("left", "right"):
            return [(compass[(e, a)], compass[(e, b)]) for e in ("top", "bottom")], False
        return [(compass[(a, e)], compass[(b, e)]) for e in ("left", "right")], False
    if {a, b} != {"left", "right"} or compass[(a,)] != compass.get(("bottom", a)):
        return None
    return [(compass[(e, a)], compass[(e, b)]) for e in ("top", "bottom")], True


class Side(NamedTuple):
    """The fold key of a towel's fold of one side onto the other (`_ends`): the fold's index and the
    step of the side's middle that `unstack` takes instead of the corners where they would fold
    differently."""

    fold: object
    pick: str
    place: str


def _middles(fold: Fold, garment: str) -> tuple[str, str]:
    compass = grammar.COMPASS[garment]
    return compass[(_side(fold.pick, True),)], compass[(_side(fold.place, True),)]


def _rekey(key: object, fold: object) -> object:
    """A step's fold key given a new fold index, keeping a Side's middle step."""
    return Side(fold, key.pick, key.place) if isinstance(key, Side) else fold


def _rest(part: Part, garment: str, folded: list[str]) -> list[str]:
    """The parts a "the other two corners" / "the remaining corners" phrase names: those of its noun
    not folded yet (Part.rest); Refusal when none is left or their number is not the one said."""
    left = [p for p in grammar.resolve(replace(part, count=None), garment) if p not in folded]
    if not left or (part.count and part.count != len(left)):
        raise Refusal(f"'{part.text}': {len(left) or 'none'} of them {'is' if len(left) == 1 else 'are'} "
                      f"left to fold ({', '.join(language.canonical_part(p) for p in left) or 'all are folded'})")
    return left


def _nouns_said(clauses: list[Clause]) -> None:
    """A part said with "one" / "ones" for its noun (Part.pro) takes the noun of the part it stands
    beside: a pick the noun of the pick before it ("the upper corners in, then the lower ones"), a
    place the noun of its own pick ("the left leg over the right one")."""
    noun = None
    for cl in clauses:
        for f in cl.folds:
            for attr in ("pick", "place"):
                part = getattr(f, attr)
                if isinstance(part, Part) and part.pro and part.noun is None and noun:
                    setattr(f, attr, replace(part, noun=noun))
                elif isinstance(part, Part) and part.noun and attr == "pick":
                    noun = part.noun


def _across_from(place: Part, garment: str) -> Part:
    """What "it" moves when it names the garment and a place is said ("fold it up to the waist"): the
    side of the garment across from the place (the bottom: both legs of trousers); Refusal when the
    place has no side (the centre)."""
    sides = grammar.sides_of(grammar.resolve(place, garment)[0], garment)
    if not sides:
        raise Refusal(f"'it' names no part here: say which part goes to the {_bare_text(place)}")
    across = frozenset(_ACROSS[s] for s in sides)
    return Part((across,), None, False, None, " ".join(sorted(across)))


def _bare_text(part: Part) -> str:
    return part.text.removeprefix("the ")


def _mirrored(fold: Fold, pick: str, garment: str) -> str | None:
    """The place of a fold that took the place of an earlier one (Fold.like) for the twin of its pick,
    when that place lies on the earlier pick's side: its twin ("the left hem up to the left knee,
    then the same with the right hem": the right knee); None otherwise."""
    like = fold.like
    if like is None or not isinstance(like.pick, Part) or not isinstance(like.place, Part):
        return None
    picks = grammar.resolve(like.pick, garment)
    if len(picks) != 1 or grammar.twin(picks[0], garment) != pick:
        return None
    places = grammar.resolve(like.place, garment, pick=picks[0])
    if len(places) != 1:
        return None
    side = grammar.sides_of(picks[0], garment) & {"left", "right"}
    return grammar.twin(places[0], garment) if side and side <= grammar.sides_of(places[0], garment) else None


# a part folded with no place said, where only one place makes sense: a sleeve folds in
DEFAULT_PLACE = {"sleeve": "centre", "cuff": "centre"}


def compose(clauses: list[Clause], garment: str, notes: list | None = None) -> list[tuple[int, str, str, bool, int]]:
    """The (clause index, pick, place, companion, fold) steps of the folds named, in the order said; a
    plural pick is one step per part (`unstack` then folds parts an earlier fold laid on each other
    as one); companion: a step figure 2 adds to a fold of one side onto the other (`_ends`, the
    waist before the leg); fold: the index of the fold said. A default place chosen (DEFAULT_PLACE) is
    said in `notes`. Raises PartError (a part the garment does not have) or Refusal."""
    steps = []
    for k, (ci, f) in enumerate(_resolved_folds(clauses)):
        if f.pick == "across":
            f = Fold(_across_from(f.place, garment), f.place, f.adverb)
        picks = _rest(f.pick, garment, [s[1] for s in steps]) if f.pick.rest else grammar.resolve(f.pick, garment)
        side = _side(f.pick)
        if garment == "towel" and side and f.place is None and f.adverb in ("up", "down", "over") \
                and {"up": "top", "down": "bottom"}.get(f.adverb, _ACROSS[side]) == _ACROSS[side]:
            to = _ACROSS[side]  # "the bottom up": the bottom onto the top, a fold in half (`_ends`)
            f = Fold(f.pick, Part((frozenset({to}),), None, False, None, to), None, along=f.along)
        ends = _ends(f, garment)
        if ends:
            key = k if ends[1] else Side(k, *_middles(f, garment))
            steps += [(ci, p, q, ends[1] and i == 0, key) for i, (p, q) in enumerate(ends[0])]
            continue
        if f.along is not None:  # "them" after "the left leg onto the right leg": both legs
            picks = list(dict.fromkeys(picks + grammar.resolve(f.along, garment, pick=picks[0])))
        one_to_many = isinstance(f.place, Part) and len(grammar.resolve(f.place, garment)) > 1
        no_mirror = f.place is None and f.adverb in ("up", "down") and not grammar.mirror(picks[0], garment, f.adverb)
        if len(picks) == 1 and (one_to_many or no_mirror):  # "the top down" of trousers: each side's waist
            picks = grammar.widen(f.pick, garment) or picks
        if f.adverb == "together" and f.place is None:  # "fold the legs together": one onto the other
            if len(picks) != 2:
                raise Refusal(f"'together' needs two parts, '{f.pick.text}' names {len(picks)}")
            steps.append((ci, picks[0], picks[1], False, k))
            continue
        if f.place is None and f.adverb is None and DEFAULT_PLACE.get(f.pick.noun) in keypoint_names(garment):
            f = Fold(f.pick, None, "in", along=f.along)
            if notes is not None:
                said = " and ".join(f"the {language.canonical_part(p)}" for p in picks)
                notes.append(f"folding {said} in to the centre")
        for i, pick in enumerate(picks):
            place = _mirrored(f, pick, garment) or _place(f, pick, len(picks), i, garment)
            if place == pick:
                raise Refusal(f"the {language.canonical_part(pick)} would go onto itself: nothing to fold")
            steps.append((ci, pick, place, False, k))
    return steps


def unstack(steps: list[tuple], garment: str, notes: list | None = None) -> list[tuple[str, str]]:
    """The (pick, place) steps of compose's (clause, pick, place, companion, fold) steps, with the
    parts of one fold that earlier folds have laid on each other folded as one stack, grasped at the
    part beneath (layout.py: "the left leg onto the right leg, then the legs up to the waist" folds
    the right leg up to the right waist, the trousers fold), and a step of a fold whose part an
    earlier step of the same fold already laid on its place dropped ("the right corners to the
    left": the top right corner's fold takes the bottom right one along); each said in `notes`. A
    step whose fold is None is never merged, and figure 2's companion step is kept. A towel's fold
    of one side onto the other (a Side key, `_ends`) is folded at its corners where the picture shows
    that this folds the same as the side's middle, else at the middle (corners folded in to the
    centre no longer span the side). Refusal for more than MAX_SUBTASKS steps."""
    out: list[tuple[str, str]] = []
    for fold, group in groupby(steps, key=lambda s: s[4]):
        group = list(group)
        if fold is None or len(group) == 1:  # nothing to merge or drop: the simulator is not asked
            out += [(s[1], s[2]) for s in group]
            continue
        said: list[str] = []
        folded = _fold_group(group, garment, tuple(out), said)
        if isinstance(fold, Side):  # the corner's fold laying the other corner is the fold in half itself
            said = [n for n in said if " already lays " not in n]
            if not layout.same_fold(garment, tuple(out), folded, [(fold.pick, fold.place)]):
                folded, said = [(fold.pick, fold.place)], []
        out += folded
        if notes is not None:
            notes += said
    if len(out) > MAX_SUBTASKS:
        raise Refusal(f"that is {len(out)} folds; a plan has at most {MAX_SUBTASKS}")
    return _corner_grasps(out, garment) if garment == "towel" else out


# a towel edge's middle -> the corners at its ends, in the order tried
EDGE_CORNERS = {"top_middle": ("top_left", "top_right"), "bottom_middle": ("bottom_left", "bottom_right"),
                "left_middle": ("top_left", "bottom_left"), "right_middle": ("top_right", "bottom_right")}


def _corner_grasps(steps: list[tuple[str, str]], garment: str) -> list[tuple[str, str]]:
    """A towel step that grasps an edge's middle ("the top edge down to the centre"), grasped at a
    corner of that edge instead where the picture shows the same fold: the corner moved as far, to
    the part that lies there (the top left corner to the left edge's middle); the corners are the
    parts the double straight, double triangle and four corners folds grasp."""
    out: list[tuple[str, str]] = []
    for pick, place in steps:
        if pick in EDGE_CORNERS:  # the simulator is asked only for these steps
            done = tuple(out)
            state = layout.after(garment, done)
            move = keypoint_xy(state, place) - keypoint_xy(state, pick)
            for corner in EDGE_CORNERS[pick]:
                there = next(iter(layout.parts_at(state, garment, keypoint_xy(state, corner) + move)), None)
                if there not in (None, corner) and layout.same_fold(garment, done, [(corner, there)], [(pick, place)]):
                    pick, place = corner, there
                    break
        out.append((pick, place))
    return out


def _fold_group(group: list[tuple], garment: str, done: tuple, notes: list) -> list[tuple[str, str]]:
    """unstack's steps for the steps of one fold, after the steps `done`; what it chose in `notes`."""
    beneath, out = set(), []
    for stack in layout.stacks(layout.after(garment, done), [s[1] for s in group]):
        beneath.add(stack[0])
        if len(stack) > 1:
            names = [f"the {language.canonical_part(p)}" for p in stack[1:]]
            above = " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)
            notes.append(f"{above} {'lie' if len(stack) > 2 else 'lies'} on the "
                         f"{language.canonical_part(stack[0])}: one fold of the "
                         f"{language.canonical_part(stack[0])} moves them together")
    companions = any(s[3] for s in group)  # figure 2's fold keeps both its actions
    for _, pick, place, _, _ in group:
        if pick not in beneath:
            continue
        if out and not companions and layout.lies_on(layout.after(garment, done + tuple(out)), pick, place):
            p, q = out[-1]  # "the right corners to the left": the first fold took both
            notes.append(f"folding the {language.canonical_part(p)} onto the {language.canonical_part(q)} "
                         f"already lays the {language.canonical_part(pick)} on the {language.canonical_part(place)}")
            continue
        out.append((pick, place))
    return out


def _with_task(clauses: list[Clause], steps: list[tuple], garment: str) -> str | None:
    """The task whose plan is the steps named, with one more of its steps for each clause that names
    no fold ("..., and then fold them again"); None if no task fits. A companion step (figure 2's
    waist, `_ends`) is left out of the match: the task's own fold of the leg folds the same half."""
    wanted = []  # per clause: its steps, or None for a vague one
    for ci, cl in enumerate(clauses):
        wanted.append(None if cl.vague else [(p, q) for c, p, q, extra, _ in steps if c == ci and not extra])
    for name, t in TASKS.items():
        plan, i = [(s.pick, s.place) for s in t.steps], 0
        if t.garment != garment:
            continue
        for part in wanted:
            n = 1 if part is None else len(part)
            if part is not None and plan[i:i + n] != part:
                break
            i += n
        else:
            if i == len(plan):
                return name
    return None


# --------------------------------------------------------------------------------------------------
# whole folds: commands that name no part ("fold the towel into a triangle", "fold the trousers")

# count words: how many folds a clause asks for ("a triangle", "in half", "once": one)
_TWO = (r"\btwice\b", r"\b(?:two|2) times\b", r"\bquarters?\b", r"\bfourths?\b", r"\bin four\b",
        r"\bsmall(?:er)?\b", r"\btiny\b", r"\bdouble\b", r"\btwo (?:\w+ )?folds\b",
        r"\binto (?:a )?(?:\w+ ){0,2}square\b")  # a square folded into a square: in half twice
_AGAIN = (r"\bagain\b", r"\bonce more\b", r"\bone more time\b")
_TIMES = (r"\btwice\b", r"\b(?:two|2) times\b")
_REPEAT = (*_TIMES, *_AGAIN)  # on a fold that names its parts: once more
_MANY = (r"\b(?:three|four|five|six|3|4|5|6) times\b(?! (?:smaller|less|as)\b)", r"\bthrice\b", r"\beighths?\b")
# one leg onto the other, said without naming either: the trousers fold's first step
_LEG_ON_LEG = (r"\bleg (?:over|onto|on to|on top of|to|on) (?:the other )?leg\b",
               r"\bone (?:\w+ )?leg (?:over|onto|on to|on top of|to|on|across) (?:the )?other\b")
_ONE = (r"\bonce\b", r"\bsingle\b", r"\bone time\b", r"\bjust one\b", r"\bone fold\b")
_SIZES = ("small", "smaller", "tiny", "little", "big", "bigger", "large", "larger", "neat", "nice",
          "simple", "perfect", "long", "narrow", "flat")
# words for the fold line along the garment's length (left onto right) or across it (bottom onto top)
_ALONG = (r"\blength(?:wise|ways)\b", r"\bvertical(?:ly)?\b", r"\bsideways\b", r"\bside to side\b",
          r"\bthe long way\b")
_ACROSS_WORDS = (r"\b(?:width|cross)(?:wise|ways)\b", r"\bhorizontal(?:ly)?\b", r"\bthe short way\b")
# the shape a command names without naming a part, in the order tried
SHAPES = {
    "diagonal": (r"\btriangles?\b", r"\bdiagonal", r"\bcorner to (?:the )?(?:opposite )?corner\b",
                 r"\bopposite corners?\b"),
    "corners": (r"\bcorners?\b.*\b(?:centre|center|middle|inward|inwards|inside|in|envelope)\b",
                r"\b(?:centre|center|middle)\b.*\bcorners\b", r"\benvelope\b"),
    "thirds": (r"\bthirds?\b", r"\btri ?fold\b", r"\bin(?:to)? three\b"),
    "half": (r"\bhal(?:f|ve|ves|ved)\b", r"\bin two\b", r"\bquarters?\b", r"\bfourths?\b", r"\bin four\b",
             r"\brectangle\b", r"\bsquare\b", r"\bstraight\b", *_ALONG, *_ACROSS_WORDS),
}
# a fold in half with no direction said: the stated default of each garment (from, to); the T-shirt
# is folded from its hem up, as in the T-shirt fold; "lengthwise": the fold line along the garment's
# length (left onto right), "widthwise" / "crosswise": across it (bottom onto top)
DEFAULT_HALF = {"towel": ("left", "right"), "tshirt": ("bottom", "top"), "trousers": ("left", "right")}
LENGTHWISE, CROSSWISE = ("left", "right"), ("bottom", "top")
# the fold a garment gets when the command names no shape ("Fold the towel", "fold it up"), and the
# task two folds in half make without a direction ("in half twice", "into quarters")
WHOLE = {"towel": "DSF", "tshirt": "TSF", "trousers": "TF"}
HALF_TWICE = {"towel": "DSF", "trousers": "TF"}
THIRDS = ("a fold into thirds places an edge a third of the way across, between named parts, and a "
          "sub-task places a part only onto a named part of the {garment}: folding in thirds is not "
          "supported (fold it in half, or name the parts)")
THIRDS_TSF = ("A T-shirt folded in thirds has each side folded in over the middle, then the narrow "
              "shirt folded up. A sub-task places a part only onto a named part, and no named part lies a "
              "third of the way across, so the nearest plan is the T-shirt fold: each side is folded in by "
              "its sleeve (the right sleeve, then the left, to the centre), then the bottom hem comes up "
              "to the collar.")


_FOLD_WORDS = {"fold", "folds", "folded", "folding", "halve", "halved", "quarter", "quarters", "tuck",
               "triangle", "triangles", "diagonal", "diagonally", "fourths", "thirds", "trifold"}


def _has(text: str, *patterns: str) -> bool:
    return any(re.search(p, text) for p in patterns)


# shorter names people give a task's fold ("the four corners fold", "an envelope fold")
TITLES_SAID = {"FCIF": ("four corners", "four corner", "corners in", "corners inward", "envelope")}


def named_task(command: str) -> str | None:
    """The task a command calls by its name ("do the T-shirt fold", "a double triangle fold"; a
    garment word of grammar.GARMENTS stands for the garment in a title)."""
    t = " ".join(grammar.words(command))
    for name, task in TASKS.items():
        head = " ".join(grammar.words(task.title)).removesuffix(" fold")
        heads = grammar.GARMENTS[task.garment] if head in grammar.GARMENTS[task.garment] else (head,)
        heads = (*heads, *TITLES_SAID.get(name, ()))
        if _has(t, *(rf"\b{re.escape(' '.join(grammar.words(h)))} folds?\b" for h in heads)):
            return name
    return None


@dataclass
class Whole:
    """What a command that names no part asks for: a task by name, a shape (SHAPES, None: no shape
    said), how many folds (None: no count said) and the sides of a fold in half (None: not said)."""

    task: str | None
    shape: str | None
    count: int | None
    sides: tuple | None


def read_whole(command: str) -> Whole:
    """Section III-B, the fold a command describes without naming a part. Count words decide how
    many folds: "a triangle", "diagonally", "in half", "once" are one fold; "twice", "quarters", "a
    small triangle" and "again" are two ("..., then fold it again": one more per clause)."""
    said = [" ".join(c) for c in grammar.clauses(command)] or [""]
    t = " ".join(said)
    if not set(t.split()) & _FOLD_WORDS and not _has(t, *SHAPES["diagonal"], *SHAPES["corners"]):
        raise Refusal("the command does not ask for a fold")
    if _has(t, *_MANY):
        raise Refusal("a plan here folds a garment at most twice the same way (in half twice, or two "
                      "diagonal folds)")
    counts = [2 if _has(c, *_TWO) or (i == 0 and _has(c, *_AGAIN)) else 1 for i, c in enumerate(said)]
    said_count = len(said) > 1 or _has(t, *_TWO, *_AGAIN, *_ONE)
    shape = next((s for s, pats in SHAPES.items() if _has(t, *pats)), None)
    sides = (LENGTHWISE if _has(t, *_ALONG) else CROSSWISE if _has(t, *_ACROSS_WORDS) else None)
    m = re.search(rf"\b(?:into|like|as) (?:a |an |the |one )?(?:(?:{'|'.join(_SIZES)}) )*([a-z]+)", t)
    if m and m.group(1) not in grammar.KNOWN_WORDS | {"rectangle", "square", "shape"}:
        raise Refusal(f"I do not know a fold that makes a {m.group(1)}: I fold in half, into a triangle, "
                      f"into quarters, the corners in, or named parts onto other parts")
    return Whole(named_task(command), shape, sum(counts) if said_count else None, sides)


def _half_steps(sides: tuple, garment: str, fold: object = 0) -> list[tuple]:
    """Compose's (clause 0, pick, place, companion, key) steps of one fold in half from sides[0] to
    sides[1], as if said ("from left to right"), their key given the fold index `fold`."""
    said = Fold(Part((frozenset({sides[0]}),), None, False, None, sides[0]),
                Part((frozenset({sides[1]}),), None, False, None, sides[1]))
    return [(0, p, q, c, _rekey(key, fold)) for _, p, q, c, key in compose([Clause("", [said])], garment)]


def _across(sides: tuple) -> tuple:
    """The default second fold in half, across the first: bottom onto top after a fold from left or
    right, left onto right after one from top or bottom."""
    return CROSSWISE if set(sides) <= {"left", "right"} else LENGTHWISE


def _task_answer(task: str, notes: list, reasoning: str = "") -> tuple:
    t = TASKS[task]
    return t.garment, reasoning or REASONING[task], [(s.pick, s.place) for s in t.steps], notes


def plan_whole(w: Whole, garment: str | None) -> tuple[str, str, list[tuple[str, str]], list[str]]:
    """(garment, reasoning, steps, notes) of a fold described without parts, or Refusal naming why.

    A task's name gives the task; a shape and a count give the folds; where the command leaves a
    sensible choice open (which way to fold in half, which diagonal) the choice is made and said in
    a note."""
    if w.task:
        kind = TASKS[w.task].garment
        if garment not in (None, kind):
            raise Refusal(f"the {TASKS[w.task].title} is a fold of {grammar.a_garment(kind)}, not of "
                          f"{grammar.a_garment(garment)}")
        return _task_answer(w.task, [])
    if garment is None and w.shape in ("diagonal", "corners"):
        garment = "towel"  # shapes only a square cloth makes name the towel
    if garment is None:
        raise Refusal("the command does not say which garment to fold (a towel, a T-shirt or trousers)")
    name, notes = grammar.a_garment(garment), []
    if w.shape in ("diagonal", "corners") and garment != "towel":
        what = "into a triangle (diagonally)" if w.shape == "diagonal" else "with its corners in"
        raise Refusal(f"{name} cannot be folded {what}: that is a fold of a square cloth, corner to "
                      f"corner, and only the towel is one")
    if w.shape == "corners":
        return _task_answer("FCIF", notes)
    if w.shape == "thirds":
        if garment == "tshirt":
            return _task_answer("TSF", notes, THIRDS_TSF)
        raise Refusal(THIRDS.format(garment=language.canonical_garment(garment)))
    if w.shape == "diagonal":
        if (w.count or 1) >= 2:
            return _task_answer("DTF", notes)
        p, q = TASKS["DTF"].steps[0].pick, TASKS["DTF"].steps[0].place
        notes.append(f"folding the {language.canonical_part(p)} onto the {language.canonical_part(q)}")
        return garment, ("The command asks for one diagonal fold: a towel folded once along a diagonal "
                         "is a triangle. No corner is named, so the top left corner goes onto the "
                         "opposite, bottom right corner (the first fold of the double triangle fold)."), \
            [(p, q)], notes
    if w.shape is None and w.count is None:
        task = WHOLE[garment]
        if garment == "towel":
            notes.append("folding it in half twice (the double straight fold)")
        return _task_answer(task, notes)
    if (w.count or 1) >= 2 and w.sides is None and garment in HALF_TWICE:
        return _task_answer(HALF_TWICE[garment], notes)
    first = w.sides or DEFAULT_HALF[garment]
    lead = "lengthwise, " if w.sides == LENGTHWISE else "crosswise, " if w.sides else ""
    folds = [first] + ([_across(first)] if (w.count or 1) >= 2 else [])
    notes += [f"folding {lead}from {first[0]} to {first[1]}"] + [f"then folding from {a} to {b}" for a, b in folds[1:]]
    said = "; ".join(notes)
    steps = unstack([s for k, sides in enumerate(folds) for s in _half_steps(sides, garment, k)],
                    garment, notes)  # the second fold in half of trousers: the legs, now one stack
    reasoning = (f"The command asks for {'two folds' if len(folds) > 1 else 'one fold'} in half and "
                 f"leaves the direction open: {said}. " + _describe(steps, ""))
    return garment, reasoning, steps, notes


# --------------------------------------------------------------------------------------------------
# the backend

def _describe(steps: Sequence[tuple[str, str]], note: str) -> str:
    said = "; then ".join(f"the {language.canonical_part(p)} goes to the {language.canonical_part(q)}"
                          for p, q in steps)
    return (f"The command names the folds, in the order said: {said}. Each fold is one grasp, move "
            f"and place.{note}")


def _halves(clauses: list[Clause], steps: list[tuple], garment: str, notes: list) -> list[tuple] | None:
    """Compose's steps with each clause that names no part but a fold in half ("..., then in half
    again") folded in half, those steps in compose's form with a fold key of their own: lengthwise
    or crosswise as said, else across the fold in half before it, or the garment's default
    direction when there is none (DEFAULT_HALF); "leg over leg" of trousers is the trousers fold's
    first step; each choice said in `notes`. None if another vague clause (a triangle, thirds, "fold
    it up") is among them. "Again" on a clause that names its fold after an earlier fold in half is
    that fold ("then in half again from left to right"), not one more."""
    out, previous = [], None
    for ci, cl in enumerate(clauses):
        if not cl.vague:
            out += [s for s in steps if s[0] == ci]
            again = previous is not None and not _has(cl.text, *_TIMES)  # "again" names this fold
            previous = next((s for f in reversed(cl.folds) if (s := _sides(f))), previous)
            if _has(cl.text, *_REPEAT) and not again:
                if not (cl.folds and _sides(cl.folds[-1])):
                    raise Refusal(f"'{cl.text}': the same parts folded a second time would not move; "
                                  f"say the second fold")
                previous = _across(previous)  # "in half from left to right twice": and once across
                out += [(ci, *s[1:]) for s in _half_steps(previous, garment, ("again", ci))]
                notes.append(f"the second fold: from {previous[0]} to {previous[1]}")
            continue
        if garment == "trousers" and _has(cl.text, *_LEG_ON_LEG):  # "leg over leg": the trousers fold's first
            p, q = TASKS["TF"].steps[0].pick, TASKS["TF"].steps[0].place
            out.append((ci, p, q, False, ("vague", ci)))
            notes.append(f"'{cl.text}': folding the {language.canonical_part(p)} onto the {language.canonical_part(q)}")
            previous = LENGTHWISE
            continue
        if not _has(cl.text, *SHAPES["half"], *_AGAIN) or _has(cl.text, *SHAPES["diagonal"], *SHAPES["thirds"]):
            return None
        said = LENGTHWISE if _has(cl.text, *_ALONG) else CROSSWISE if _has(cl.text, *_ACROSS_WORDS) else None
        previous = said or (_across(previous) if previous else DEFAULT_HALF[garment])
        out += [(ci, *s[1:]) for s in _half_steps(previous, garment, ("vague", ci))]
        notes.append(f"'{cl.text}': folding from {previous[0]} to {previous[1]}")
    return out


def _sides(fold: Fold) -> tuple | None:
    a, b = _side(fold.pick), _side(fold.place)
    return (a, b) if a and b and a != b else None


def plan_steps(command: str, scene_garment: str | None = None) -> tuple[str, str, list[tuple[str, str]], list[str]]:
    """(garment, reasoning, [(pick, place), ...], notes) of a command; Refusal / PartError if it
    cannot be planned. scene_garment: the garment of the scene, used when the command names none.
    notes: the choices made where the command left them open ("folding from left to right")."""
    _check_words(command)
    clauses = [parse_clause(c) for c in grammar.clauses(command)]
    named = grammar.garments_named(command)
    garment = named.pop() if named else scene_garment
    _refs_to_garment(clauses)
    if any(c.folds for c in clauses):  # "Could you fold the tee? Sleeves in first, ...": the steps say how
        clauses = [c for c in clauses if c.asks or not c.vague]
    _nouns_said(clauses)
    if not any(c.folds for c in clauses):
        if not any(c.vague for c in clauses):
            raise Refusal("the command does not ask for a fold")
        return plan_whole(read_whole(command), garment)
    if named_task(command) and not any(f.place is not None or f.adverb for c in clauses for f in c.folds):
        return plan_whole(read_whole(command), garment)  # "do the four corners fold": a task by its name
    note, candidates, notes = "", [garment] if garment else list(GARMENT_KINDS), []
    errors: list[PartError] = []
    for g in candidates:
        try:
            steps = compose(clauses, g, notes)
        except PartError as exc:
            errors.append(exc)
            continue
        if not garment and len(candidates) > 1:
            note = f" No garment is named; the parts are those of {grammar.a_garment(g)}."
        break
    else:
        if garment:
            raise Refusal(str(errors[0]))
        if len({e.phrase for e in errors}) == 1:
            raise Refusal(f"no garment I know has a {errors[0].phrase}: I fold a towel, a T-shirt or trousers")
        raise Refusal("no one garment has all the parts named ("
                      + "; ".join(str(e).split(";")[0] for e in errors) + ")")
    if any(c.vague for c in clauses) or any(_has(c.text, *_REPEAT) for c in clauses):
        task = _with_task(clauses, steps, g) if any(c.vague for c in clauses) else None
        if task is not None:
            return _task_answer(task, [])
        halves = _halves(clauses, steps, g, notes)
        if halves is None:
            vague = next(c.text for c in clauses if c.vague or _has(c.text, *_REPEAT))
            raise Refusal(f"'{vague}' does not say which fold: say which part goes where or which way, "
                          f"e.g. 'fold it in half from left to right'")
        out = unstack(halves, g, notes)
        return g, _describe(out, note + "".join(f" Chosen: {n}." for n in notes)), out, notes
    out = unstack(steps, g, notes)
    if any(s[3] for s in steps):
        note += (f" {grammar.a_garment(g).capitalize()} {'have' if g == 'trousers' else 'has'} no point at the "
                 "middle of a side, so a fold of one side onto the other moves both ends of that side, "
                 "top first (figure 2: the waist, then the leg).")
    return g, _describe(out, note + "".join(f" Chosen: {n}." for n in notes)), out, notes


def last_command(messages: Sequence[dict]) -> tuple[str, str | None]:
    """The command (and scene) of the last user message that states one."""
    if not isinstance(messages, (list, tuple)) or not messages:
        raise ValueError("messages must be a non-empty list of {'role', 'content'} dicts")
    users = [m.get("content", "") for m in messages if isinstance(m, dict) and m.get("role") == "user"]
    if not users or not all(isinstance(u, str) for u in users):
        raise ValueError("messages hold no user message with text content")
    for content in reversed(users):
        cmd = re.search(r"^\s*Command:\s*(.+)$", content, re.M)
        if cmd:
            scene = re.search(r"^\s*Scene:\s*(.+)$", content, re.M)
            return cmd.group(1).strip(), scene.group(1).strip() if scene else None
    return users[-1].strip(), None


def rule_based(messages: Messages) -> str:
    """The offline planner backend (messages -> text): the command of the last user message planned by
    the rules above, answered in the prompt's output format with reasoning, or 'CANNOT: <why>. I can
    do: ...'."""
    command, scene = last_command(messages)
    try:
        garment, reasoning, steps, notes = plan_steps(command, grammar.detect_garment(scene) if scene else None)
    except (Refusal, PartError) as exc:
        return f"{REFUSAL_PREFIX} {exc}. I can do: {CAN_DO}."
    return format_answer(reasoning, [language.instruction(p, q, garment) for p, q in steps], notes)
