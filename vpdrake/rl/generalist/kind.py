"""Whether a CONFIG or MODEL argument names the generalist, decided by what the file says, not by its name.

The commands ask before they know which stack to load (`vpdrake train`, `evaluate`, `plan --planner`),
so this module imports neither torch, SB3 nor Drake, and it reads a model zip's metadata without
unpickling anything (an SB3 zip's `data` entry is JSON; its pickles stay unread).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

from vpdrake.util.folders import package_folder
from vpdrake.util.typed_yaml import read_yaml

CONFIG_DIR = package_folder("rl", "configs")
CONFIG_PREFIX = "generalist-"   # bundled generalist configs: vpdrake/rl/configs/generalist-*.yaml
PLANNER_KIND = "generalist"     # the `planner:` value of a generalist config and of its run folder's config.yaml
SHIPPED_NAME = "generalist"     # `--planner generalist`, `vpdrake evaluate generalist`: the shipped model
# The generalist's feature extractors live here (VoxelCNN, VoxelCNNWithVector); SB3 writes the class into
# the zip's JSON metadata as "<class 'vpdrake.rl.generalist.features.VoxelCNN'>".
_FEATURES = "vpdrake.rl.generalist.features."
_MAX_METADATA_BYTES = 64 << 20  # the shipped model's is 1.2 MB; a larger one is not a model vpdrake wrote


def bundled_generalist_configs() -> list[str]:
    """Names of the bundled generalist training configs (generalist-*)."""
    return sorted(p.stem for p in CONFIG_DIR.glob(f"{CONFIG_PREFIX}*.yaml"))


def is_generalist(name_or_path: str | Path) -> bool:
    """True where a CONFIG or MODEL argument names the generalist: "generalist" (the shipped model), a bundled
    generalist-* config, a YAML file saying planner: generalist, or a model zip of a generalist run.

    A model zip is one by its run folder's config.yaml (planner: generalist) or, without one beside it (a
    checkpoint, a copied model), by its metadata's feature extractor. A YAML file that cannot be read is
    refused in one line (VpdrakeError): neither loader could read it either.
    """
    text = str(name_or_path)
    if text == SHIPPED_NAME or text in bundled_generalist_configs():
        return True
    path = Path(text)
    if not path.is_file():
        return False
    if path.suffix in (".yaml", ".yml"):
        return _planner(path) == PLANNER_KIND
    if path.suffix == ".zip":
        beside = path.with_name("config.yaml")
        return _planner(beside) == PLANNER_KIND if beside.is_file() else _zip_names_generalist(path)
    return False


def _planner(path: Path) -> Any:
    """The `planner` key of a YAML file (None where it has none or is not a mapping)."""
    raw = read_yaml(path, f"config {path}")
    return raw.get("planner") if isinstance(raw, dict) else None


def _zip_names_generalist(path: Path) -> bool:
    """The SB3 zip's JSON metadata names one of the generalist's feature extractors (False if it is no SB3 zip)."""
    try:
        with zipfile.ZipFile(path) as z:
            if z.getinfo("data").file_size > _MAX_METADATA_BYTES:
                return False
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, RuntimeError, RecursionError):  # Runtime: encrypted
        return False
    kwargs = data.get("policy_kwargs") if isinstance(data, dict) else None
    extractor = kwargs.get("features_extractor_class") if isinstance(kwargs, dict) else None
    return isinstance(extractor, str) and _FEATURES in extractor
