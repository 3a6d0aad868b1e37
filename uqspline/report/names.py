"""File names from captions: a stable, unique ASCII slug per table of a page.

Examples
--------
>>> slug("Key results (Monte Carlo unless marked)")
'key-results'
>>> slug("Posterior of μ × γ in 90 % intervals")
'posterior-of-mu-x-gamma-in-90-pct-intervals'
>>> slug("P(unstable) per torque level with its Monte Carlo interval, and γ's percentiles")
'p-unstable-per-torque-level-with-its-monte-carlo'
>>> names = UniqueNames(); [names.take("Data"), names.take("Data"), names.take("")]
['data', 'data-2', 'table']
"""
from __future__ import annotations

import re
import unicodedata

__all__ = ["UniqueNames", "slug"]

#: Symbols of the pages spelled out (NFKD leaves Greek letters and these as they are).
_SPELLED = {"μ": "mu", "γ": "gamma", "β": "beta", "σ": "sigma", "δ": "delta", "ω": "omega", "Ω": "omega",
            "λ": "lambda", "%": " pct ", "×": " x ", "≥": " ge ", "≤": " le ", "′": "", "'": ""}

#: Longest slug (characters); a longer one is cut at a word boundary.
MAX_LENGTH = 48
#: Where a caption's subject ends and its qualification starts.
_QUALIFIERS = re.compile(r" \(|: |; |, | — | – ")


def slug(text: str, default: str = "table") -> str:
    """Lower-case ASCII words of the subject of ``text`` (what comes before its first
    parenthesis, colon, semicolon, comma or dash, when that has two words or more) joined by
    hyphens, at most :data:`MAX_LENGTH` characters (cut between words); ``default`` when nothing
    is left."""
    head = _QUALIFIERS.split(str(text), maxsplit=1)[0]
    text = head if len(re.findall(r"\w+", head)) >= 2 else text
    spelled = "".join(_SPELLED.get(ch, ch) for ch in str(text))
    ascii_text = unicodedata.normalize("NFKD", spelled).encode("ascii", "ignore").decode("ascii")
    words = re.findall(r"[a-z0-9]+", ascii_text.lower())
    out = ""
    for word in words:
        candidate = f"{out}-{word}" if out else word
        if len(candidate) > MAX_LENGTH:
            break
        out = candidate
    return out or (words[0][:MAX_LENGTH] if words else default)


class UniqueNames:
    """Hands out slugs that are unique on one page: a repeated one gets ``-2``, ``-3`` …"""

    def __init__(self) -> None:
        self._taken: set[str] = set()

    def take(self, text: str, default: str = "table") -> str:
        base = slug(text, default)
        name, k = base, 2
        while name in self._taken:
            name, k = f"{base}-{k}", k + 1
        self._taken.add(name)
        return name
