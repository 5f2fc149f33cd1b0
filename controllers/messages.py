"""The wording of errors about configuration tables, shared by every table.

A message about a key reads ``<file>: <table.key>: <rule>``; the rules here are the
ones for a key or a name the table does not know, with the closest known one
(:mod:`difflib`) where there is a close one:

* ``unknown key (did you mean 'speed'?); allowed: type, waypoints, speed``
* ``must be one of tripod, ripple, wave, got 'wvae' (did you mean 'wave'?)``
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(word, options: Iterable) -> str:
    """`` (did you mean 'x'?)`` for the option closest to ``word``, or ``""``."""
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, [str(o) for o in options], n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def unknown_key(word: str, allowed: Iterable, context: str = "") -> str:
    """The rule of a key ``word`` the table does not take (``context``: a qualifier
    after "unknown key", such as ``" for type 'line'"``)."""
    allowed = [str(a) for a in allowed]
    return f"unknown key{context}{did_you_mean(word, allowed)}; allowed: {', '.join(allowed)}"


def not_one_of(value, allowed: Iterable) -> str:
    """The rule of a name ``value`` that is none of ``allowed``."""
    allowed = [str(a) for a in allowed]
    return f"must be one of {', '.join(allowed)}, got {value!r}{did_you_mean(value, allowed)}"
