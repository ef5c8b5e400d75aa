"""The JSON Schema files of vpdrake's JSON documents (plan.json, verify --json) and the schema_version each carries.

Each kind of document has its own integer schema_version, raised by one whenever its format changes in a way its
schema notices (a key added, removed or renamed, a type changed); the schema file shipped beside this module
describes exactly the version this vpdrake writes (its schema_version is a `const`). Reading the schemas needs no
validator: they are plain JSON, read with the standard library.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from vpdrake.util.errors import VpdrakeError

SCHEMA_DIR = Path(__file__).parent
# The version each document kind has in this vpdrake.
PLAN_SCHEMA_VERSION = 1           # plan.json of one setup (programs/<name>/, and each setup_k/ of a multi-setup plan)
SETUPS_PLAN_SCHEMA_VERSION = 1    # the top plan.json of a multi-setup plan
VERIFY_SCHEMA_VERSION = 1         # `vpdrake verify --json` of one program, and of a multi-setup folder
# The plan.json versions `vpdrake verify` reads; a plan.json without schema_version predates versioning and is
# read as before (what verify reads of it is checked key by key).
KNOWN_PLAN_VERSIONS = (1,)
# The schema files, by the document they describe (the order docs/json.md lists them in).
SCHEMA_FILES = {
    "plan": "plan.schema.json",
    "setups_plan": "setups_plan.schema.json",
    "verify": "verify.schema.json",
    "verify_setups": "verify_setups.schema.json",
}


@cache
def _load(file: str) -> str:
    return (SCHEMA_DIR / file).read_text(encoding="utf-8")


def load_schema(kind: str) -> dict[str, Any]:
    """The JSON Schema (a fresh dict) of a document kind, a key of SCHEMA_FILES."""
    return json.loads(_load(SCHEMA_FILES[kind]))


def all_schemas() -> dict[str, dict[str, Any]]:
    """Every shipped schema by its $id (what a `$ref` between them names)."""
    return {s["$id"]: s for s in (load_schema(k) for k in SCHEMA_FILES)}


def versions() -> dict[str, int]:
    """Each document kind's schema_version, as its schema file states it (the `const` of its schema_version)."""
    return {k: load_schema(k)["properties"]["schema_version"]["const"] for k in SCHEMA_FILES}


def check_plan_version(doc: Any, path: str | Path) -> None:
    """Refuse (VpdrakeError) a plan.json whose schema_version this vpdrake does not read; one without it passes."""
    if not isinstance(doc, dict) or "schema_version" not in doc:
        return
    version = doc["schema_version"]
    if type(version) is int and version in KNOWN_PLAN_VERSIONS:
        return
    made = doc.get("vpdrake_version")
    by = f" (written by vpdrake {made})" if isinstance(made, str) else ""
    known = ", ".join(map(str, KNOWN_PLAN_VERSIONS))
    raise VpdrakeError(f"{path}: schema_version {json.dumps(version)}{by} is not one this vpdrake reads "
                       f"({known}); verify it with the vpdrake that wrote it, or re-run `vpdrake plan`")
