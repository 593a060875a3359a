"""Where the shared data lies: `shared/` beside the repository (tests skip, saying why, when it
does not exist)."""

from pathlib import Path

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())
SHARED = ROOT.parent / "shared" / "data" / "ethucy"
