"""Label vocabularies shared by every stage. Intents are always mapped by *name*."""

from __future__ import annotations

INTENT_NAMES: tuple[str, ...] = ("SSS", "EPS", "ASS", "Recon", "NM")
"""The five collective intents, in a fixed order: index = class id everywhere in mrtgn."""

INTENT_INDEX: dict[str, int] = {name: i for i, name in enumerate(INTENT_NAMES)}

MISSION_INTENTS: tuple[str, ...] = ("SSS", "EPS", "ASS", "Recon")
"""Intents flown as coordinated phased missions (NM aircraft have phase 0)."""

PHASES: tuple[int, ...] = (1, 2, 3)
PHASE_NONE = 0
"""Phase label of NM aircraft."""
PHASE_UNKNOWN = -1
"""Phase label where the source has none (e.g. the published dataset)."""

ROLE_NAMES: tuple[str, ...] = (
    "striker",
    "left_flanker",
    "right_flanker",
    "decoy",
    "penetrator",
    "escort",
    "attacker",
    "recon",
    "nm",
)
"""Roles the simulator records; index = role id in graph files (-1 = unknown)."""

ROLE_INDEX: dict[str, int] = {name: i for i, name in enumerate(ROLE_NAMES)}

MISSION_ROLES: dict[str, tuple[str, ...]] = {
    "SSS": ("striker", "left_flanker", "right_flanker", "decoy"),
    "EPS": ("penetrator", "escort"),
    "ASS": ("attacker", "left_flanker", "right_flanker", "decoy"),
    "Recon": ("recon",),
    "NM": ("nm",),
}
"""Roles allowed in each mission."""


def intent_index(name: str) -> int:
    """Class id of an intent name; raises KeyError for an unknown name."""
    return INTENT_INDEX[name]
