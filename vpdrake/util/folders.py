"""Where the repository's data lives (models, bundled workpieces, programs, caches)."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
MODELS_DIR = REPO_ROOT / "models"
UR10E_URDF = MODELS_DIR / "ur10e" / "ur10e.urdf"
N35_DIR = MODELS_DIR / "ensenso_n35"
WORKPIECES_DIR = REPO_ROOT / "workpieces"
PROGRAMS_DIR = REPO_ROOT / "programs"
# The seed paper's two meshes, beside the repository (not shipped with the package).
SEED_MESHES_DIR = REPO_ROOT.parent / "shared" / "reference" / "workpieces"


def cache_dir() -> Path:
    """Per-user cache folder (visibility matrices, converted meshes); `VPDRAKE_CACHE` overrides it."""
    root = Path(os.environ.get("VPDRAKE_CACHE", Path.home() / ".cache" / "vpdrake"))
    root.mkdir(parents=True, exist_ok=True)
    return root
