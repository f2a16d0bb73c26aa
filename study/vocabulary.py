"""The study's words: mapping names, tasks, attempts, outcomes, Likert questions (paper §7).

Mapping names have one spelling everywhere (files, records, reports, configurations):
``"NA-PM"`` (naive affine, paper §4.2.1) and ``"TPS-PM"`` (thin-plate spline, §4.2.2).
Command lines and profiles also accept the short aliases (``napm``, ``tps``, any case);
:func:`mapping_name` turns any accepted spelling into the canonical one.
"""

from __future__ import annotations

from typing import Final

from study.errors import UserError

NA_PM: Final[str] = "NA-PM"
TPS_PM: Final[str] = "TPS-PM"
MAPPINGS: Final[tuple[str, ...]] = (NA_PM, TPS_PM)
#: accepted input spellings (lower case) -> canonical name
MAPPING_ALIASES: Final[dict[str, str]] = {"na-pm": NA_PM, "napm": NA_PM, "na": NA_PM,
                                          "tps-pm": TPS_PM, "tps": TPS_PM}
SHORT: Final[dict[str, str]] = {NA_PM: "NA", TPS_PM: "TPS"}  # axis and column labels

#: Where a participant's numbers come from: "real" (a person in a study: the paper's p1-p5 or
#: one you recorded), "simulated" (the simulation stage), "example" (invented values that show
#: the folder format, such as tests/data/participant_example). Sources are never pooled.
SOURCES: Final[tuple[str, ...]] = ("real", "simulated", "example")
#: Sources whose absence the report names; an absent "example" cohort is simply not shown.
EXPECTED_SOURCES: Final[tuple[str, ...]] = ("real", "simulated")


def source_label(source: str) -> str:
    """How reports and figures name a cohort: "Real", "Simulated", "Example (invented)"."""
    return "Example (invented)" if source == "example" else source.capitalize()


TASKS: Final[tuple[int, ...]] = (1, 2, 3, 4, 5)  # paper §7.2
#: Minimum number of atomic movements per task (paper §7.2, Table 4 row "atm").
ATOMIC_MOVES: Final[dict[int, int]] = {1: 4, 2: 12, 3: 8, 4: 8, 5: 8}
MAX_ATTEMPTS: Final[int] = 3  # "each specific task being offered a maximum of 3 trials"
OUTCOMES: Final[tuple[str, ...]] = ("success", "fail")
QUESTIONS: Final[tuple[str, ...]] = ("Q1", "Q2")  # Likert: smoothness, boundary difficulty
FREE_TEXT: Final[tuple[str, ...]] = ("Q3", "Q4", "Q5")
LIKERT_RANGE: Final[tuple[int, int]] = (1, 5)


def mapping_name(value: object, where: str = "mapping") -> str:
    """The canonical mapping name ("NA-PM" or "TPS-PM") of any accepted spelling."""
    name = MAPPING_ALIASES.get(value.strip().lower()) if isinstance(value, str) else None
    if name is None:
        raise UserError(f"{where} {value!r}: expected one of {', '.join(MAPPINGS)} (or the "
                        "aliases napm, tps)")
    return name
