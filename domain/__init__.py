"""The PDDL domain (the core artifact), the shared data types and the error root."""

from pathlib import Path

DOMAIN_DIR = Path(__file__).resolve().parent
TABLETOP_DOMAIN = DOMAIN_DIR / "tabletop.pddl"
