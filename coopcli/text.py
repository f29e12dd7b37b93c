"""Words in messages and reports."""

from __future__ import annotations


def plural(n: int, noun: str, plural_noun: str | None = None) -> str:
    """'1 map', '2 maps', '0 maps' ('1 city', '2 cities' with plural_noun='cities')."""
    return f"{n} {noun if n == 1 else plural_noun or noun + 's'}"
