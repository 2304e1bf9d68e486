"""The planner's words for the recogniser (paper section III-A meets III-B): the prompt that names
them, and the words a heard word may stand for.

Everything here is derived from the planner's lexicon (planning/grammar.py) and the command
language (data/language.py); no second word list is typed.

- `vocabulary()`: every word the planner's grammar knows (garments, verbs, sides, nouns and their
  plurals, quantifiers, prepositions, adverbs, connectives, shape words) and every word of the
  known commands and the part phrasings.
- `prompt()`: a short text naming the garments, the parts, the directions and the connectives;
  Whisper reads it as the text said before the utterance (its initial prompt), which tilts the
  decoder toward these words ("centre", not "same tab").
- `near(word)`: the vocabulary words a mishearing of `word` may stand for: the same word after
  number words ("4" -> "four") and spelling ("center" -> "centre"), its singular or plural, words
  that sound alike by a small phonetic key (`sound`: "write" and "right", "for" and "four"), and
  words one or two letters away ("lift" -> "left", "of" -> "on").
- `heard_words(text)` / `sentence(words)`: a transcript as the planner's words and back.
asr.candidates replaces heard words by their near() words and keeps what the planner plans.
"""
from __future__ import annotations

import re
from functools import lru_cache
from typing import Iterable, Sequence

from t2f_lite.data import language as L
from t2f_lite.planning import grammar as G

NUMBER_WORDS = {str(n): w for n, w in enumerate(("zero", "one", "two", "three", "four", "five", "six",
                                                 "seven", "eight", "nine", "ten"))}


def _words_of(phrases: Iterable[str]) -> set[str]:
    return {w for p in phrases for w in G.words(p) if w.isalpha() and (len(w) > 1 or w == "a")}


@lru_cache(maxsize=1)
def vocabulary() -> frozenset[str]:
    """Every word the planner's grammar and the command language know (lower case; "tshirt" is
    the one word of "T-shirt", as grammar.words writes it)."""
    lexicon = [G.VERBS, G.SIDES, G.NOUNS_SAID, G.PLURALS_SAID, G.QUANTIFIERS, G.DETERMINERS,
               G.INDEFINITE, G.PREPS, G.ADVERBS, G.SHAPE_WORDS, G.REFS, G.CONNECTIVES, G.LEADING,
               G.ACTIONS, G.OTHER_GARMENTS, *G.GARMENTS.values()]
    phrases = [p for group in lexicon for p in group]
    phrases += [c for _, c in L.commands("all")]
    phrases += [p for v in L.PARTS.values() for p in (*v["seen"], *v["unseen"])]
    phrases += [t for t in (*L.SEEN_TEMPLATES, *L.UNSEEN_TEMPLATES)]
    phrases += ["in half from left to right", "halve"]
    return frozenset(_words_of(phrases))


def prompt() -> str:
    """The recogniser's prompt: the garments (two everyday words of each), parts, directions and
    connectives the planner knows, then one command of each garment built from the grammar's nouns
    (a part "of the" garment "to" another part), in the planner's spelling."""
    garments = [w for g in G.GARMENTS for w in L.GARMENT_WORDS[g]["seen"][:2]]
    nouns = list(dict.fromkeys(n for n in G.NOUNS_SAID.values() if n != "side"))
    sides = list(dict.fromkeys(G.SIDES.values()))
    plurals = [w for w, n in G.PLURALS_SAID.items() if n in ("corner", "sleeve", "leg")]
    links = [c for c in G.CONNECTIVES if "then" in c.split()]
    examples = []
    for kind, name in zip(G.GARMENTS, garments[::2]):
        (noun, table), *_ = G.NOUNS[kind].items()
        (pick_sides, _), *_, (place_sides, _) = table.items()
        examples.append(f"fold the {' '.join(pick_sides)} {noun} of the {name} to the "
                        f"{' '.join(place_sides)} {noun}")
    return (f"Fold the {', the '.join(garments[:-1])} or the {garments[-1]}. "
            f"The {', '.join(sides)} {', '.join(nouns)}; both {', '.join(plurals)}. "
            f"Fold it in half from {sides[2]} to {sides[3]}, {', '.join(links)}. "
            + sentence(G.words(", then ".join(examples))) + ".")


# --------------------------------------------------------------------------------------------------
# what a heard word may stand for

_SOUND_RULES = ((r"^wr", "r"), (r"^kn", "n"), (r"^wh", "w"), (r"gh", ""), (r"ph", "f"), (r"ck", "k"),
                (r"c(?=[eiy])", "s"), (r"c", "k"), (r"q", "k"), (r"x", "ks"), (r"z", "s"), (r"dg", "j"),
                (r"th", "0"), (r"sh|ch|tio", "x"), (r"(?<=.)[aeiouyhw]", ""), (r"(.)\1+", r"\1"))


def sound(word: str) -> str:
    """A small phonetic key of a word: consonants as said, vowels after the first letter dropped
    ("right" and "write" -> "rt", "four" and "for" -> "fr", "centre" and "center" -> "sntr")."""
    w = word.lower()
    for pattern, repl in _SOUND_RULES:
        w = re.sub(pattern, repl, w)
    return w


@lru_cache(maxsize=1024)
def _sound_of(word: str) -> str:
    return sound(word)


def edit_distance(a: Sequence, b: Sequence) -> int:
    """Levenshtein distance of two sequences (letters or words)."""
    prev = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        cur = [i]
        for j, y in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y)))
        prev = cur
    return prev[-1]


def normal_word(word: str) -> str:
    """A heard word in the planner's spelling: digits as number words, "center" as "centre"."""
    w = word.lower()
    w = NUMBER_WORDS.get(w, w)
    return "centre" if w == "center" else w


@lru_cache(maxsize=4096)
def near(word: str) -> tuple[str, ...]:
    """The vocabulary words a heard word may stand for, nearest first (the word itself first when
    the vocabulary holds it): same sound key, singular / plural, within one letter (words of up to
    four letters) or two letters (longer words) or one sound of the key; and, for a word the
    vocabulary does not hold, two words run together ("shorting" -> "shirt in", "dressing" ->
    "dress in": a vocabulary word and a short one within two letters of it)."""
    w = normal_word(word)
    vocab = vocabulary()
    key = sound(w)
    scored = []
    for v in vocab:
        if v == w:
            continue
        letters = edit_distance(w, v)
        sounds = edit_distance(key, _sound_of(v))
        plural = v in (w + "s", w + "es") or w in (v + "s", v + "es")
        limit = 1 if min(len(w), len(v)) <= 4 else 2
        if plural or sounds == 0 or letters <= limit or (sounds == 1 and letters <= 3 and len(w) >= 4):
            scored.append((min(letters, 2 * sounds + (not plural)), v))
    if w not in vocab and len(w) >= 5:
        short = [v for v in vocab if 2 <= len(v) <= 3]
        for a in vocab:
            if len(a) < 3 or a[0] != w[0] or abs(len(a) - len(w)) > 4:
                continue
            for b in short:
                d = edit_distance(w, a + b)
                if d <= 2:
                    scored.append((d + 1, f"{a} {b}"))
    return ((w,) if w in vocab else ()) + tuple(dict.fromkeys(v for _, v in sorted(scored)))


def heard_words(text: str) -> list[str]:
    """The words of a transcript as the planner reads them (grammar.words: lower case, "T-shirt"
    as "tshirt", the marks , . kept), digits and spelling normalised."""
    return [normal_word(w) for w in G.words(text)]


def sentence(words: Sequence[str]) -> str:
    """Words back to a command text in the planner's spelling, without a closing mark ("Fold the
    left sleeve of the T-shirt to the centre")."""
    text = " ".join(words).replace("tshirt", "T-shirt")
    text = re.sub(r" ([,.;!?])", r"\1", text).rstrip(" ,.;!?")
    return text[:1].upper() + text[1:]
