"""Text from files, made safe to print on a terminal.

A graph file may hold any text — a title with ``ESC [2J`` (clear the screen),
``ESC ] 52`` (write the clipboard), a fake newline followed by a fake message,
a right-to-left override. Every command prints such text through :func:`clean`,
which shows each control or invisible formatting character as an escape
(``\\x1b``, ``\\n``, ``\\u202e``), as git and less do; printable text of any
script passes unchanged.

Examples
--------
>>> clean("Thomsen \\x1b[2J surface")
'Thomsen \\\\x1b[2J surface'
>>> clean("two\\nlines"), clean("two\\nlines", newlines=True)
('two\\\\nlines', 'two\\nlines')
>>> clean("Käferböck — λ²")
'Käferböck — λ²'
>>> clean_json('{"t": "\\x9b2J"}')
'{"t": "\\\\u009b2J"}'
"""
from __future__ import annotations

import re

__all__ = ["clean", "clean_json"]

# a quick test for the characters that may need escaping; each hit is checked exactly
_SUSPECT = re.compile("[\x00-\x1f\x7f-\xa0\u00ad\u0600-\u0605\u061c\u115f\u1160\u180e\u200b-\u200f"
                      "\u2028-\u202e\u2060-\u206f\u3164\ufe00-\ufe0f\ufeff\ufff0-\uffff\ud800-\udfff"
                      "\U000e0000-\U000e0fff\U000f0000-\U0010ffff]")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(ch: str) -> str:
    named = _NAMED.get(ch)
    if named is not None:
        return named
    o = ord(ch)
    return f"\\x{o:02x}" if o < 0x100 else (f"\\u{o:04x}" if o < 0x10000 else f"\\U{o:08x}")


def clean(text: object, *, newlines: bool = False) -> str:
    """``text`` with every control or invisible formatting character escaped.

    ``newlines=True`` keeps line breaks (for text the program laid out itself);
    everything else that is not printable — C0 and C1 controls, DEL, bidi
    overrides, zero-width and other format characters, lone surrogates — is escaped.
    """
    s = text if isinstance(text, str) else str(text)
    if _SUSPECT.search(s) is None:
        return s
    out = []
    for ch in s:
        if ch == " " or (ch.isprintable() and not _SUSPECT.match(ch)):
            out.append(ch)
        elif ch == "\n" and newlines:
            out.append(ch)
        elif ch.isprintable() and ch not in "\x7f\xa0\xad":  # a printable rarity the quick test caught
            out.append(ch)
        else:
            out.append(_escape(ch))
    return "".join(out)


def clean_json(text: str) -> str:
    """JSON text with the controls JSON leaves raw (DEL, C1, bidi and format characters) as ``\\uXXXX``.

    Those can only occur inside JSON strings, where the escape means the same character.
    """
    if _SUSPECT.search(text) is None:
        return text
    out = []
    for ch in text:
        if ch in "\n\t " or (ch.isprintable() and ch not in "\x7f\xa0\xad"):
            out.append(ch)
        elif ord(ch) < 0x10000:
            out.append(f"\\u{ord(ch):04x}")
        else:  # a surrogate pair, as JSON writes one
            v = ord(ch) - 0x10000
            out.append(f"\\u{0xD800 + (v >> 10):04x}\\u{0xDC00 + (v & 0x3FF):04x}")
    return "".join(out)
