"""The seafloor classes: codes, names, colours and flag meanings, in one place (method.md §2).

Cells and ping footprints carry an int8 class code. Codes 0-2 are the classifier's classes; -1 marks an
invalid cell (too few points) or an unknown footprint; -2 an unlabelled cell in training data.
"""
from __future__ import annotations

CRUST, NODULES, SEDIMENT = 0, 1, 2
INVALID, UNLABELLED = -1, -2

CLASS_NAMES = ("crust", "nodules", "sediment")                  # index = code
CLASS_CODES = {name: code for code, name in enumerate(CLASS_NAMES)}
# thesis figures: crust red, nodules green, sediment blue; invalid cells light grey
CLASS_COLOURS = {CRUST: "#d62728", NODULES: "#2ca02c", SEDIMENT: "#1f77b4", INVALID: "#dddddd"}


def code_name(code: int, *, invalid: str = "invalid") -> str:
    """The name of a class code (``invalid`` for -1, ``unlabelled`` for -2)."""
    code = int(code)
    if 0 <= code < len(CLASS_NAMES):
        return CLASS_NAMES[code]
    return {INVALID: invalid, UNLABELLED: "unlabelled"}.get(code, "unknown")


def flag_attrs(invalid: str = "invalid") -> dict[str, object]:
    """CF ``flag_values``/``flag_meanings`` attributes of a class-code variable."""
    return {"flag_values": [INVALID, *range(len(CLASS_NAMES))], "flag_meanings": " ".join((invalid, *CLASS_NAMES))}
