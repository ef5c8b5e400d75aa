"""Text from users (file names, paths, options) made safe to print: no control character reaches the terminal."""

from __future__ import annotations

import re

# C0/C1 controls (newline, carriage return, ESC starting ANSI sequences), DEL, and the Unicode line
# separators and bidirectional overrides that can make printed text read differently from what it is.
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def printable(text: object) -> str:
    """str(text) with every unsafe character written as its Python escape (\\n, \\x1b, \\u202e), so one line stays one."""
    return _UNSAFE.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), str(text))
