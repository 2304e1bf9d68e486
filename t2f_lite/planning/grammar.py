"""The words of a folding command: the grammar of the offline planner (paper section III-B) and of
the spoken commands the ASR hears (section III-A), both built from the same lexicon.

A command is a sequence of clauses joined by connectives ("then", "and then", "after that", "and"
or a comma before a verb; `clauses`). Each clause is read as a list of chunks (`chunks`):

    verb     fold, bring, move, put, lay, tuck, ...
    garment  towel, T-shirt, pants, ... (language.GARMENT_WORDS and everyday words)
    part     [quantifier] [the] SIDES [and [the] SIDES] [quantifier] NOUN[s] [of the SIDES NOUN], or
             sides alone, or a phrasing of language.PARTS: "the left sleeve", "both top corners", "the
             right and left sleeves", "the top left, top right and bottom left corners", "the top two
             corners", "the bottom", "the cuff of the right leg", "the bottom of the legs" (the
             hems), "the corner at the top left"
    prep     to, onto, over, into, towards, on top of, ... (the next part is where the pick goes)
    adverb   in / inward (to the centre), up / down / over (to the part across the garment),
             together (the first of two parts onto the second)
    half     "in half", "halve";   shape: words that name a whole fold (twice, triangle, quarters)
    ref      it, them, "both" said alone ("fold both up");   other: "the other (leg)";
    vague    "one leg", "corner to corner"
    alien    a garment there is none of (jacket);   action: something that is no fold (iron)
    unknown  a noun outside the grammar in a part's place ("the drawer"), so a refusal can name it
    word     any other word (kept, so that a command of nothing but such words is refused)

What a part phrase means is garment-specific (`resolve`): COMPASS gives each garment's points by
the sides that name them ("the top left" of a towel is its top left corner, of a T-shirt its left
shoulder, of trousers the left waist; "the bottom" of trousers is both hems), NOUNS the points a
noun names ("sleeve": left -> left_sleeve). A direction is a part phrase too: "in half from left to
right" folds the left of the garment onto its right, which is the left edge onto the right edge of a
towel, the left sleeve onto the right sleeve of a T-shirt, the left leg onto the right leg of
trousers. Plural parts expand in the order the task library folds them (a towel's corners round
from the top left, as in the four corners inward fold; the right sleeve before the left, as in the
T-shirt fold; the left leg before the right).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import NamedTuple, Sequence

from t2f_lite.data import language
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names

# --------------------------------------------------------------------------------------------------
# the lexicon

GARMENTS = {  # garment kind -> the words for it (every language.GARMENT_WORDS phrasing is here)
    "towel": ("towel", "towels", "cloth", "square cloth", "washcloth", "rag", "napkin", "handkerchief",
              "hanky", "dishcloth", "facecloth", "flannel", "serviette", "square"),
    "tshirt": ("tshirt", "tshirts", "shirt", "shirts", "tee", "tees", "tee shirt", "teeshirt", "jersey",
               "polo"),
    "trousers": ("trousers", "trouser", "pants", "pant", "pair of trousers", "pair of pants", "jeans",
                 "slacks", "chinos", "joggers", "sweatpants", "leggings", "khakis", "trackpants"),
}
DETERMINED = ("square",)  # garment words only after "the", "this", ...: "the square", not "into a square"
OTHER_GARMENTS = ("jacket", "coat", "dress", "skirt", "sock", "socks", "sweater", "jumper", "hoodie",
                  "shorts", "scarf", "blanket", "sheet", "blouse", "hat", "glove", "gloves", "underwear",
                  "cardigan", "vest", "suit", "bag")
ACTIONS = ("iron", "wash", "dry", "cut", "sew", "wear", "hang", "roll", "unfold", "spread", "flatten",
           "throw", "clean", "wipe", "crumple", "twist", "stretch", "shake", "press", "steam", "bleach",
           "dye", "burn", "tear", "rip", "scrunch", "smooth", "unroll", "mend", "launder")
VERBS = ("fold", "folds", "folding", "bring", "move", "put", "lay", "place", "take", "tuck", "grab",
         "grasp", "pick", "lift", "pull", "flip", "carry", "set", "drop", "get")
SIDES = {"left": "left", "right": "right", "top": "top", "upper": "top", "bottom": "bottom",
         "lower": "bottom"}
NOUNS_SAID = {  # word -> noun; plurals below
    "corner": "corner", "edge": "edge", "side": "side", "half": "side", "sleeve": "sleeve",
    "arm": "sleeve", "cuff": "cuff", "shoulder": "shoulder", "leg": "leg", "knee": "knee",
    "waist": "waist", "waistband": "waist", "waistline": "waist", "hem": "hem", "collar": "collar",
    "neckline": "collar", "neck": "collar", "neckband": "collar", "crotch": "crotch", "ankle": "hem",
    "centre": "centre", "center": "centre", "inner": "centre", "middle": "middle", "chest": "chest",
}
PLURALS_SAID = {w + "s": n for w, n in NOUNS_SAID.items()
                if w not in ("half", "crotch", "centre", "center", "inner", "middle", "neck", "chest")}
PLURALS_SAID["halves"] = "side"
PLURALS_SAID["bottoms"] = "hem"  # "fold the bottoms of the legs up": the hems
QUANTIFIERS = {"both": 2, "two": 2, "three": 3, "four": 4, "all": 0, "each": 0, "every": 0}
DETERMINERS = ("the", "its", "my", "this", "that", "these", "those", "your")
INDEFINITE = ("a", "an", "one", "another")
PREPS = ("on top of", "to", "onto", "on", "over", "into", "in", "towards", "toward", "at", "upon",
         "across")
ADVERBS = {"in": "in", "inward": "in", "inwards": "in", "inside": "in", "up": "up", "upward": "up",
           "upwards": "up", "down": "down", "downward": "down", "downwards": "down", "over": "over",
           "across": "over", "together": "together"}
SHAPE_WORDS = ("twice", "again", "once", "more", "times", "quarter", "quarters", "fourths", "thirds",
               "third", "triangle", "triangles", "diagonal", "diagonally", "double", "straight",
               "envelope")
REFS = ("it", "them", "they")
CONNECTIVES = ("and then", "and after that", "and afterwards", "and next", "and finally", "then",
               "after that", "afterwards", "next", "finally")
PURPOSE = ("that", "they", "it", "the", "both", "all", "each", "every", "its", "their")  # "so ..."
INTERJECTIONS = ("right", "ok", "okay", "alright", "so", "well", "now", "hey", "robot")
LEADING = ("first", "firstly", "please", "now")  # words a clause may start with, dropped

# the points of each garment by the sides that name them, clockwise from the top left
COMPASS = {
    "towel": {("top", "left"): "top_left", ("top",): "top_middle", ("top", "right"): "top_right",
              ("right",): "right_middle", ("bottom", "right"): "bottom_right",
              ("bottom",): "bottom_middle", ("bottom", "left"): "bottom_left", ("left",): "left_middle"},
    "tshirt": {("top", "left"): "left_shoulder", ("top",): "collar", ("top", "right"): "right_shoulder",
               ("right",): "right_sleeve", ("bottom", "right"): "bottom_right",
               ("bottom",): "bottom_middle", ("bottom", "left"): "bottom_left", ("left",): "left_sleeve"},
    "trousers": {("top", "left"): "left_waist", ("top",): "waist_middle", ("top", "right"): "right_waist",
                 ("right",): "right_leg", ("bottom", "right"): "right_leg", ("bottom", "left"): "left_leg",
                 ("left",): "left_leg"},
}


def _edges(kind: str) -> dict:
    return {s: p for s, p in COMPASS[kind].items() if len(s) == 1}


def _pair(left: str, right: str, first: str = "left") -> dict:
    pair = {("left",): left, ("right",): right}
    return pair if first == "left" else dict(reversed(pair.items()))


NOUNS = {  # garment -> noun -> {sides: keypoint}, in the order a plural expands
    "towel": {"corner": {s: p for s, p in COMPASS["towel"].items() if len(s) == 2},
              "edge": _edges("towel"), "side": _edges("towel"),
              "hem": {(): "bottom_middle", ("bottom",): "bottom_middle"},
              "centre": {(): "centre"}, "middle": {(): "centre"}},
    "tshirt": {"sleeve": _pair("left_sleeve", "right_sleeve", first="right"),
               "cuff": _pair("left_sleeve", "right_sleeve", first="right"),
               "shoulder": _pair("left_shoulder", "right_shoulder"),
               "collar": {(): "collar"}, "hem": {(): "bottom_middle", ("bottom",): "bottom_middle"},
               "corner": {("bottom", "left"): "bottom_left", ("bottom", "right"): "bottom_right"},
               "edge": _edges("tshirt"), "side": _edges("tshirt"),
               "centre": {(): "centre"}, "middle": {(): "centre"}, "chest": {(): "centre"}},
    "trousers": {"leg": _pair("left_leg", "right_leg"), "cuff": _pair("left_leg", "right_leg"),
                 "hem": _pair("left_leg", "right_leg"), "knee": _pair("left_knee", "right_knee"),
                 "waist": {(): "waist_middle", **_pair("left_waist", "right_waist")},
                 "crotch": {(): "crotch"}, "edge": _edges("trousers"), "side": _edges("trousers"),
                 "centre": {(): "centre"}, "middle": {(): "centre"}},
}


def _phrases(options: Sequence[str]) -> list[tuple[str, ...]]:
    return [tuple(words(o)) for o in options]


# --------------------------------------------------------------------------------------------------
# words and clauses

def words(text: str) -> list[str]:
    """Lower-case words and the marks , . ; (language.words keeps no punctuation); "T-shirt" and
    "t shirt" become the one word "tshirt"."""
    text = re.sub(r"\bt[\s-]*shirt", "tshirt", text.lower())
    return re.findall(r"[a-z0-9]+|[,.;!?]", text)


def _match(w: Sequence[str], i: int, phrases) -> int:
    """The length of the longest phrase (word tuple) at w[i:], 0 if none."""
    return max((len(p) for p in phrases if tuple(w[i:i + len(p)]) == p), default=0)


_CONNECTIVES = _phrases(CONNECTIVES)
_VERBS = set(VERBS) | {"halve"}


def clauses(text: str) -> list[list[str]]:
    """The clauses of a command, in the order said: split at connectives, at . ; ! ?, and at "and"
    or a comma before a verb ("tuck the sleeves in and fold the bottom up"); any other comma joins
    ("fold it in half, right over left"). Each clause's words, without a leading "first" or "please";
    of a purpose said after "so" only where it says the parts go ("the corners so that they meet at
    the centre": the corners at the centre)."""
    w, out, cur, i, purpose = words(text), [], [], 0, False
    while i < len(w):
        n = _match(w, i, _CONNECTIVES)
        before_verb = w[i] in (",", "and") and i + 1 < len(w) and w[i + 1] in _VERBS
        if n or before_verb or w[i] in ".;!?":
            out.append(cur)
            cur, i, purpose = [], i + max(n, 1), False
            continue
        purpose |= w[i] == "so" and cur != [] and i + 1 < len(w) and w[i + 1] in PURPOSE
        purpose &= not _match(w, i, _PREPS)
        if w[i] != "," and not purpose:
            cur.append(w[i])
        i += 1
    out.append(cur)
    for c in out:
        while c and c[0] in LEADING:
            c.pop(0)
    if len(w) > 1 and w[0] in INTERJECTIONS and w[1] == "," and out and out[0] and out[0][0] == w[0]:
        out[0].pop(0)  # "Right, fold the towel ...": a word said before the command, not a side
    return [c for c in out if c]


# --------------------------------------------------------------------------------------------------
# chunks

class Chunk(NamedTuple):
    """One unit of a clause: its kind (see the module docstring), its meaning and the words said."""

    kind: str
    value: object
    text: str


@dataclass(frozen=True)
class Part:
    """A part phrase as said. groups: the sides of each conjunct ("the right and left sleeves": right,
    then left); noun: the noun (None: sides alone, "the bottom"); plural; count: the number a
    quantifier gives (0: "all", "each"; None: no quantifier); exact: the part a language.PARTS
    phrasing of the same words names; garment: a garment word inside it ("the towel corners"); rest:
    said as "the other two corners", "the remaining corners": those not folded yet; pro: said with
    "one" / "ones" for its noun ("the lower ones"), which the part said before it gives."""

    groups: tuple
    noun: str | None
    plural: bool
    count: int | None
    text: str
    exact: str | None = None
    garment: str | None = None
    rest: bool = False
    pro: bool = False


_GARMENT_PHRASES = {p: kind for kind, opts in GARMENTS.items() for p in _phrases(opts)}
_EXACT = {tuple(language.words(p)): part for part, v in language.PARTS.items()
          for p in v["seen"] + v["unseen"] + (part.replace("_", " "),)}
_PREPS = _phrases(PREPS)
# nouns that name one of several parts: said without "the" or a side ("corner to corner", "leg over
# leg") they name no part but the shape of a fold
_PAIRED = {n for table in NOUNS.values() for n, t in table.items() if sum(1 for k in t if k) >= 2}
KNOWN_WORDS = (set(VERBS) | set(SIDES) | set(NOUNS_SAID) | set(PLURALS_SAID) | set(QUANTIFIERS)
               | set(DETERMINERS) | set(INDEFINITE) | set(ADVERBS) | set(SHAPE_WORDS) | set(REFS)
               | set(OTHER_GARMENTS) | set(ACTIONS) | set(LEADING) | {w for p in _GARMENT_PHRASES for w in p}
               | {w for p in _PREPS + _CONNECTIVES for w in p}
               | {"of", "and", "from", "half", "halve", "halved", "other", "remaining", "rest", "table"})


def _garment_at(w: Sequence[str], i: int, determined: bool = False) -> tuple[str | None, int]:
    """The garment kind a garment word at w[i:] names and its length; a DETERMINED word only when
    `determined` (said after "the": "fold the square", not "fold it into a square")."""
    n = _match(w, i, _GARMENT_PHRASES)
    if not n or (" ".join(w[i:i + n]) in DETERMINED and not determined):
        return None, 0
    return _GARMENT_PHRASES[tuple(w[i:i + n])], n


_AXIS = {"left": {"left", "right"}, "right": {"left", "right"}, "top": {"top", "bottom"},
         "bottom": {"top", "bottom"}}


def _sides_at(w: Sequence[str], i: int) -> tuple[list[frozenset], int]:
    """Side groups at w[i:]: "left", "top left", "right and left", "right and the left"; a side on an
    axis the group already has starts the next group ("top left, top right and bottom left": three)."""
    groups, cur = [], set()
    while i < len(w):
        if w[i] in SIDES:
            side = SIDES[w[i]]
            if _AXIS[side] & cur:
                groups.append(frozenset(cur))
                cur = set()
            cur.add(side)
            i += 1 + (w[i + 1:i + 2] == ["hand"] and side in ("left", "right"))  # "the right-hand corner"
            continue
        j = i + 1 + (w[i + 1:i + 2] == ["the"])
        if not (cur and w[i] == "and" and j < len(w) and w[j] in SIDES):
            break
        groups.append(frozenset(cur))
        cur, i = set(), j
    return groups + [frozenset(cur)] if cur else groups, i


def _noun_at(w: Sequence[str], k: int) -> tuple[str | None, bool]:
    if k < len(w) and w[k] in NOUNS_SAID:
        return NOUNS_SAID[w[k]], False
    if k < len(w) and w[k] in PLURALS_SAID:
        return PLURALS_SAID[w[k]], True
    return None, False


def _part_at(w: Sequence[str], i: int, conjoin: bool = True) -> tuple[object, int]:
    """A part phrase at w[i:] -> (a Part, "vague" for an indefinite one, or None; its end index);
    conjoin: "the left sleeve and the right sleeve" is one (plural) part."""
    j, count, definite, indefinite = i, None, False, False
    while j < len(w) and (w[j] in QUANTIFIERS or w[j] in DETERMINERS or w[j] in INDEFINITE
                          or (w[j] == "of" and count is not None)):
        if w[j] in QUANTIFIERS:
            count = max(count or 0, QUANTIFIERS[w[j]])
        definite |= w[j] in DETERMINERS
        indefinite |= w[j] in INDEFINITE
        j += 1
    exact_n = _match(w, j, _EXACT)
    exact = Part((), None, False, None, " ".join(w[j:j + exact_n]), _EXACT.get(tuple(w[j:j + exact_n])))
    groups, k = _sides_at(w, j)
    if groups and k < len(w) and w[k] in QUANTIFIERS and _noun_at(w, k + 1)[1]:  # "the top two corners"
        count, k = QUANTIFIERS[w[k]], k + 1
    garment, n = _garment_at(w, k)
    if garment and (groups or _noun_at(w, k + n)[1]):  # "the left trouser leg", "the towel corners"
        k += n
    else:
        garment = None
    noun, plural = _noun_at(w, k)
    k += noun is not None
    pro = bool(groups) and not noun and k < len(w) and w[k] in ("one", "ones")  # "the lower ones"
    if pro:
        plural, k = w[k] == "ones", k + 1
    if groups == [frozenset({"bottom"})] and not noun and w[k:k + 2] == ["of", "the"]:
        of_groups, end = _sides_at(w, k + 2)
        if _noun_at(w, end)[0] == "leg":  # "the bottom of the (left) legs": their hems
            groups, (noun, plural), k = of_groups, ("hem", _noun_at(w, end)[1]), end + 1
    if noun and len(groups) <= 1 and w[k:k + 2] in (["at", "the"], ["on", "the"]):  # "the corner at the top left"
        after, end = _sides_at(w, k + 2)
        both = (groups[0] if groups else frozenset()) | (after[0] if len(after) == 1 else frozenset())
        if len(after) == 1 and not _noun_at(w, end)[0] and not ({"left", "right"} <= both or {"top", "bottom"} <= both):
            groups, k = [both], end
    if noun and not groups and w[k:k + 2] == ["of", "the"]:  # "the cuff of the right leg"
        of_groups, end = _sides_at(w, k + 2)
        if of_groups and _noun_at(w, end)[0]:
            groups, k = of_groups, end + 1
        elif noun in ("hem", "cuff") and _noun_at(w, end)[0] == "leg":  # "the hems of the legs"
            k = end + 1
    if exact_n > k - j or (exact_n and not noun and not groups):
        return exact, j + exact_n
    if not noun and not groups:
        return None, i
    if noun in _PAIRED and not groups and count is None and not plural and (indefinite or not definite) \
            and (indefinite or _shape_after(w, k, noun)):
        return "vague", k  # "one leg", "corner to corner": the shape of a fold, not a part
    if plural and not groups and noun == "side":
        groups = [frozenset({"left"}), frozenset({"right"})]  # a garment's sides: its left and right
    part = Part(tuple(groups) or (frozenset(),), noun, plural or count is not None or len(groups) > 1,
                count, " ".join(w[j:k]), _EXACT.get(tuple(w[j:k])), garment, pro=pro)
    if conjoin and noun and w[k:k + 1] == ["and"]:  # "the left sleeve and the right sleeve"
        more, end = _part_at(w, k + 1)
        if isinstance(more, Part) and more.noun == noun and more.count is None and more.groups[0]:
            part = Part(part.groups + more.groups, noun, True, count, f"{part.text} and {more.text}",
                        None, garment or more.garment)
            k = end
    return part, k


def _shape_after(w: Sequence[str], k: int, noun: str) -> bool:
    """Whether a bare noun at w[k - 1] is the shape of a fold ("corner to corner", "leg over leg",
    "sleeve to the other"), unless a prep follows it and then another noun: "hem to collar" names
    the hem."""
    for size in (1, 2, 3):  # the second noun of "corner to corner"
        if k - 2 - size >= 0 and _match(w, k - 1 - size, _PREPS) == size and _noun_at(w, k - 2 - size)[0] == noun:
            return True
    n = _match(w, k, _PREPS)
    if k >= len(w) or not n:
        return True
    j = k + n + (k + n < len(w) and w[k + n] in DETERMINERS)
    if j < len(w) and w[j] in ("other", "opposite"):
        return True
    nxt = _noun_at(w, j)[0]
    return nxt is None or nxt == noun  # "hem to collar": another noun, so a part


def chunks(clause: Sequence[str]) -> list[Chunk]:
    """The chunks of one clause's words (see the module docstring); words the grammar knows but that
    carry no meaning here ("the", "of", "please") are dropped."""
    w, out, i = list(clause), [], 0
    while i < len(w):
        chunk, n = _chunk_at(w, i, out)
        if chunk is not None:
            out.append(chunk)
        i += n
    return out


_PLACE_AFTER_TOP = set(SIDES) | set(NOUNS_SAID) | set(PLURALS_SAID) | set(ADVERBS) | {"of", "to", "onto"}


def _chunk_at(w: Sequence[str], i: int, before: list) -> tuple[Chunk | None, int]:
    """The chunk at w[i] (None for a dropped word) and how many words it takes."""
    x, nxt, d = w[i], w[i + 1] if i + 1 < len(w) else "", int(w[i] in DETERMINERS)
    if (x == "in" and nxt in ("half", "two")) or x in ("halve", "halved"):
        return Chunk("half", None, " ".join(w[i:i + 1 + (x == "in")])), 1 + (x == "in")
    if x == "in" and nxt in SHAPE_WORDS:  # "in thirds", "in quarters"
        return None, 1
    rest = 2 if nxt in ("other", "remaining") else 4 if w[i + 1:i + 4] == ["rest", "of", "the"] else 0
    if x == "the" and rest:  # "the other two corners", "the rest of the corners": those not folded yet
        part, end = _part_at(w, i + rest)
        if isinstance(part, Part) and part.plural and part.noun:
            return Chunk("part", replace(part, rest=True, text=" ".join(w[i:end])), " ".join(w[i:end])), end - i
    if x == "the" and nxt == "other":
        n = 3 if i + 2 < len(w) and (w[i + 2] in NOUNS_SAID or w[i + 2] == "one") else 2
        return Chunk("other", None, " ".join(w[i:i + n])), n
    garment, n = _garment_at(w, i + d, determined=bool(d))
    if garment and not _noun_at(w, i + d + n)[1]:
        return Chunk("garment", garment, " ".join(w[i:i + d + n])), d + n
    part, end = _part_at(w, i)
    if isinstance(part, Part) and before and before[-1].kind == "prep" and _match(w, end, _PREPS):
        part, end = _part_at(w, i, conjoin=False)  # "to the right corner and the left corner to ...": two folds
    if d and nxt == "top" and end == i + 2 and before and before[-1].kind == "verb" and (
            end == len(w) or w[end] not in _PLACE_AFTER_TOP or w[end:end + 2] == ["in", "half"]):
        return Chunk("garment", "tshirt", " ".join(w[i:end])), 2  # "fold the top": a shirt
    if part is not None:
        return Chunk("vague" if part == "vague" else "part", part, " ".join(w[i:end])), end - i
    if x in ("both", "all") and (nxt in ADVERBS or nxt in ("of", "") or _match(w, i + 1, _PREPS)):
        n = 3 if w[i + 1:i + 3] in (["of", "them"], ["of", "it"], ["of", "these"], ["of", "those"]) else 1
        return Chunk("ref", "them", " ".join(w[i:i + n])), n  # "fold both up": what was folded, "them"
    n = _match(w, i, _PREPS)
    if x in ADVERBS and (not n or _match(w, i + 1, _PREPS) or not _starts_target(w, i + 1, x)):
        return Chunk("adverb", ADVERBS[x], x), 1  # "in" before a prep or nothing: "fold it in"
    if n:
        return Chunk("prep", " ".join(w[i:i + n]), " ".join(w[i:i + n])), n
    if d and nxt and nxt not in KNOWN_WORDS and (
            i + 2 == len(w) or w[i + 2] == "of" or _match(w, i + 2, _PREPS) or w[i + 2] in ADVERBS):
        return Chunk("unknown", nxt, nxt), 2  # "the drawer": a noun the grammar does not know
    kind = ("verb" if x in VERBS else "ref" if x in REFS else "shape" if x in SHAPE_WORDS
            else "alien" if x in OTHER_GARMENTS else "action" if x in ACTIONS
            else None if x in KNOWN_WORDS else "word")
    return (Chunk(kind, x, x) if kind else None), 1


def _starts_target(w: Sequence[str], i: int, before: str) -> bool:
    """True when w[i:] starts a part, a garment or an unknown noun, so that the word before it is a
    prep; after "in" only the middle or an unknown noun does ("in the middle", "in the drawer"; "the
    left sleeve in, the right sleeve in")."""
    j = i + (i < len(w) and w[i] in DETERMINERS)
    if j >= len(w):
        return False
    part = _part_at(w, i)[0]
    unknown = j > i and w[j] not in KNOWN_WORDS
    if before == "in":
        return unknown or (isinstance(part, Part) and part.noun in ("centre", "middle"))
    return part is not None or _garment_at(w, j, determined=j > i)[0] is not None or unknown


# --------------------------------------------------------------------------------------------------
# what a part phrase means on a garment

class PartError(ValueError):
    """A part phrase names nothing (or too many things) on the garment; the message says which parts
    there are. `.phrase`: the phrase as said, without its article."""

    def __init__(self, message: str, phrase: str = ""):
        super().__init__(message)
        self.phrase = phrase


def a_garment(garment: str) -> str:
    """"a towel", "a T-shirt", "trousers": the garment as the subject of a sentence."""
    name = language.canonical_garment(garment)
    return name if name.endswith("s") else f"a {name}"


def part_names(garment: str) -> str:
    """The canonical names of a garment's parts, comma separated (for messages)."""
    return ", ".join(language.canonical_part(p) for p in keypoint_names(garment))


def sides_of(part: str, garment: str) -> frozenset:
    """The sides that name a part on a garment (its COMPASS or NOUNS entry with the most sides)."""
    best = frozenset()
    for table in [COMPASS[garment], *NOUNS[garment].values()]:
        for s, p in table.items():
            if p == part and len(s) > len(best):
                best = frozenset(s)
    return best


def _lookup(table: dict, sides: frozenset, plural: bool) -> list[str]:
    keys = {frozenset(s): p for s, p in table.items()}
    if sides in keys and not (plural and not sides and len(keys) > 1):
        return [keys[sides]]
    above = [(len(s - sides), p) for s, p in keys.items() if s > sides]
    fewest = min((n for n, _ in above), default=0)
    return list(dict.fromkeys(p for n, p in above if n == fewest))


def _pick_side(table: dict, sides: frozenset, pick: str, garment: str) -> str | None:
    """resolve's place said without a side of one axis: the point of `table` with the pick's side on
    that axis added (left / right first, then top / bottom where the place names left or right),
    if the garment has it and it is not the pick itself; else None."""
    keys = {frozenset(s): p for s, p in table.items()}
    own = sides_of(pick, garment)
    for axis, needs_side in (({"left", "right"}, False), ({"top", "bottom"}, True)):
        add = own & axis
        if add and not sides & axis and (sides or not needs_side):
            found = keys.get(sides | add)
            if found and found != pick:
                return found
    return None


def resolve(part: Part, garment: str, pick: str | None = None) -> list[str]:
    """The keypoints of `garment` a part phrase names, in order; PartError if it names none.

    pick: the part being moved, when `part` is where it goes: a place said without left or right
    takes the pick's side when the garment has one ("both legs up to the waist": each leg to the
    waist on its side; "the cuff of the right leg up to the knee": the right knee), and a place said
    with left or right but not top or bottom takes the pick's top or bottom ("the bottom right corner
    to the left": the bottom left corner, straight across)."""
    name = language.canonical_garment(garment)
    table = COMPASS[garment] if part.noun is None else NOUNS[garment].get(part.noun)
    found: list[str] = []
    for sides in part.groups if table is not None else ():
        kept = _pick_side(table, sides, pick, garment) if pick else None
        if kept:
            found.append(kept)
            continue
        got = _lookup(table, sides, part.plural)
        if not got:
            found = []
            break
        if len(got) > 2 and not part.plural:
            raise PartError(f"'{part.text}' could be any of {', '.join(language.canonical_part(p) for p in got)}"
                            f" of the {name}: say which")
        found += got
    if not found and part.exact in keypoint_names(garment):
        found = [part.exact]
    if not found:
        has = "have" if a_garment(garment) == name else "has"
        raise PartError(f"{a_garment(garment)} {has} no {_bare(part.text)}; its parts: {part_names(garment)}",
                        _bare(part.text))
    found = list(dict.fromkeys(found))
    if part.count and part.count != len(found):
        raise PartError(f"'{part.text}': the {name} has {len(found)} of them here, not {part.count} "
                        f"({', '.join(language.canonical_part(p) for p in found)})")
    return found


def widen(part: Part, garment: str) -> list[str]:
    """The points of the garment a side phrase spans, one per side below it: "the top" of trousers
    (the middle of the waist) spans the left and the right waist; a noun said without a side whose
    middle point has others beside it spans what its plural names ("the waist" of trousers: both
    waists, so "fold the waist down to the knees" takes each side's waist to its knee); [] for other
    phrases."""
    if len(part.groups) != 1:
        return []
    if part.noun is not None:
        table = NOUNS[garment].get(part.noun, {})
        return _lookup(table, frozenset(), True) if () in table and len(table) > 1 and not part.groups[0] else []
    keys = {frozenset(k): p for k, p in COMPASS[garment].items()}
    sides = part.groups[0]
    below = [(len(k - sides), p) for k, p in keys.items() if k > sides]
    fewest = min((n for n, _ in below), default=0)
    return list(dict.fromkeys(p for n, p in below if n == fewest))


def _bare(text: str) -> str:
    w = text.split()
    while w and (w[0] in DETERMINERS or w[0] in QUANTIFIERS or w[0] == "of"):
        w = w[1:]
    return " ".join(w) or text


def mirror(part: str, garment: str, adverb: str) -> str | None:
    """The point across the garment from a part (COMPASS): "up" from the bottom to the top, "down"
    the other way, "over" from left to right or right to left (top to bottom for a part with no
    side). None when there is none (a corner "over" could go two ways)."""
    s = sides_of(part, garment)
    flip = {"left": "right", "right": "left", "top": "bottom", "bottom": "top"}
    if adverb == "up" and "bottom" in s:
        t = s - {"bottom"} | {"top"}
    elif adverb == "down" and "top" in s:
        t = s - {"top"} | {"bottom"}
    elif adverb == "over" and len(s) == 1:
        t = frozenset(flip[x] for x in s)
    else:
        return None
    return {frozenset(k): p for k, p in COMPASS[garment].items()}.get(t)


def twin(part: str, garment: str) -> str | None:
    """"The other" of a part: its left-right twin (left_knee <-> right_knee), None if it has none."""
    swapped = re.sub(r"left|right", lambda m: {"left": "right", "right": "left"}[m.group()], part)
    return swapped if swapped != part and swapped in keypoint_names(garment) else None


# --------------------------------------------------------------------------------------------------
# garments

def garments_named(text: str) -> set[str]:
    """The garment kinds a text names by a garment word (or "the top" of "fold the top")."""
    found = set()
    for c in (c for cl in clauses(text) for c in chunks(cl)):
        if c.kind == "garment" or (c.kind == "part" and c.value.garment):
            found.add(c.value if c.kind == "garment" else c.value.garment)
    return found


def garments_fitting(text: str) -> list[str]:
    """The garment kinds on which every part phrase of a text names a part (GARMENT_KINDS order);
    all of them when the text names no part."""
    parts = [c.value for cl in clauses(text) for c in chunks(cl) if c.kind == "part"]
    out = []
    for g in GARMENT_KINDS:
        try:
            for p in parts:
                resolve(p, g)
        except PartError:
            continue
        out.append(g)
    return out


def detect_garment(text: str) -> str | None:
    """The garment kind a text is about: the one it names, else the only one whose parts it names
    ("fold both sleeves in": a T-shirt); None if it names several, or none and its parts fit several."""
    named = garments_named(text)
    if named:
        return named.pop() if len(named) == 1 else None
    fitting = garments_fitting(text)
    return fitting[0] if len(fitting) == 1 and len(fitting) < len(GARMENT_KINDS) else None
