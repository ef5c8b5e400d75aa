"""plan.json and `vpdrake verify --json` against the JSON Schemas shipped in vpdrake/schemas/, by the jsonschema
library: real CLI outputs of a box part (one setup by --views and by --coverage, `plan --json -`, a multi-setup
plan's top and setup plan.json, verify of a program, of an edited program it does not replay, of the multi-setup
folder) validate;
every key removed, every value retyped and an unknown key in every object fail (the schemas are not vacuous);
the versions the writers stamp are the schemas' consts; every property is described and every fixed object closed;
docs/json.md is the generator's output and lists every key a real output holds."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import trimesh
from jsonschema import Draft202012Validator
from referencing import Registry, Resource

from vpdrake.schemas import (PLAN_SCHEMA_VERSION, SCHEMA_FILES, SETUPS_PLAN_SCHEMA_VERSION, VERIFY_SCHEMA_VERSION,
                             all_schemas, load_schema, versions)
from vpdrake.schemas.docs import main as docs_main
from vpdrake.schemas.docs import render, rows

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "json.md"
PLATE = (0.30, 0.20, 0.03)  # m: a box, planned in seconds; its flip is a second setup
# Keys a real document may lack, by the writers (plan_files.py): the target of a --coverage plan, the setup of a
# multi-setup plan's setup_k/plan.json, the stages that did not run. Removing any other key must fail.
OPTIONAL = {"plan": {"coverage.target", "setup", "timings_s.neighbours_s", "timings_s.planner_s"}}


def vpdrake(*args: str, ok: tuple[int, ...] = (0,)) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *args], capture_output=True, text=True,
                       timeout=900)
    assert r.returncode in ok, f"vpdrake {' '.join(args)}: exit {r.returncode}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> dict[str, tuple[str, Any]]:
    """Every kind of document the CLI writes, by a name: (schema kind, the parsed document)."""
    tmp = tmp_path_factory.mktemp("json_schemas")
    plate = tmp / "plate.obj"
    trimesh.creation.box(PLATE).export(plate)
    on_table = ["--pose", "1.25", "-0.6", "1.0", "0", "0", "0", "--on-table", "--time-limit", "2"]
    docs: dict[str, tuple[str, Any]] = {}
    one = tmp / "one"
    # A box, not a bundled part: the format is the same for any part, and its plans take seconds, not a minute.
    docs["plan --json -"] = ("plan", json.loads(vpdrake("plan", str(plate), *on_table, "--views", "2", "--out",
                                                        str(one), "--json", "-").stdout))
    docs["plan.json"] = ("plan", _read(one / "plan.json"))
    vpdrake("plan", str(plate), *on_table, "--coverage", "0.9", "--refine-views", "0", "--out", str(tmp / "c"))
    docs["plan.json --coverage"] = ("plan", _read(tmp / "c" / "plan.json"))
    multi = tmp / "multi"
    vpdrake("plan", str(plate), *on_table, "--setups", "2", "--out", str(multi))
    docs["setups plan.json"] = ("setups_plan", _read(multi / "plan.json"))
    for k in (1, 2):
        docs[f"setup_{k}/plan.json"] = ("plan", _read(multi / f"setup_{k}" / "plan.json"))
    docs["verify"] = ("verify", json.loads(vpdrake("verify", str(one / "program.script"), "--json", "-").stdout))
    # A program edited by hand is not the one vpdrake writes for its plan.json: checked, not replayed (exit 1).
    edited = tmp / "edited"
    shutil.copytree(one, edited)
    script = edited / "program.script"
    script.write_text(_nudge_first_view(script.read_text()))
    docs["verify, not replayed"] = ("verify", json.loads(vpdrake("verify", str(script), "--json", "-",
                                                                 ok=(1,)).stdout))
    docs["verify setups"] = ("verify_setups", json.loads(vpdrake("verify", str(multi), "--json", "-").stdout))
    return docs


def _read(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


def _nudge_first_view(program: str) -> str:
    """The program with its first view's first joint changed in the last digit (still a valid program)."""
    match = re.search(r"movej\(\[(-?\d+\.\d+)(,[^\]]*\][^\n]*# view 0)", program)
    assert match is not None, "no movej to view 0 in program.script"
    value = match.group(1)
    nudged = value[:-1] + ("1" if value[-1] != "1" else "2")
    return program[:match.start(1)] + nudged + program[match.end(1):]


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry().with_resources((i, Resource.from_contents(s)) for i, s in all_schemas().items())


def validator(kind: str, registry: Registry) -> Draft202012Validator:
    schema = load_schema(kind)
    Draft202012Validator.check_schema(schema)  # the schema itself is well-formed draft 2020-12
    return Draft202012Validator(schema, registry=registry)


NAMES = ["plan --json -", "plan.json", "plan.json --coverage", "setups plan.json", "setup_1/plan.json",
         "setup_2/plan.json", "verify", "verify, not replayed", "verify setups"]


@pytest.mark.parametrize("name", NAMES)
def test_every_real_output_validates(outputs, registry, name):
    kind, doc = outputs[name]
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
              for e in validator(kind, registry).iter_errors(doc)]
    assert not errors, f"{name} ({SCHEMA_FILES[kind]}):\n" + "\n".join(errors[:20])


def test_the_outputs_hold_the_variants_the_schemas_allow(outputs):
    """The runs above reach each optional key and null the schemas allow, so each is validated for real."""
    assert "target" in outputs["plan.json --coverage"][1]["coverage"]
    assert "target" not in outputs["plan.json"][1]["coverage"]
    assert outputs["setup_2/plan.json"][1]["setup"]["index"] == 2 and "setup" not in outputs["plan.json"][1]
    kinds = {w["kind"] for w in outputs["plan.json"][1]["program"]["waypoints"]}
    assert {"home", "view"} <= kinds
    probabilities = [s["probability"] for s in outputs["setups plan.json"][1]["setups"]]
    assert probabilities[0] is None and isinstance(probabilities[1], float)    # as given, then a stable pose
    replayed, edited = outputs["verify"][1], outputs["verify, not replayed"][1]
    assert replayed["replayed"] and replayed["ok"] and replayed["views"]
    assert not edited["replayed"] and edited["coverage"] is None and edited["views"] is None
    assert [s["index"] for s in outputs["verify setups"][1]["setups"]] == [1, 2]


def test_plan_json_on_stdout_is_the_file(outputs):
    assert outputs["plan --json -"][1] == outputs["plan.json"][1]


def test_schema_versions_are_what_the_writers_stamp(outputs):
    assert versions() == {"plan": PLAN_SCHEMA_VERSION, "setups_plan": SETUPS_PLAN_SCHEMA_VERSION,
                          "verify": VERIFY_SCHEMA_VERSION, "verify_setups": VERIFY_SCHEMA_VERSION}
    for name, (kind, doc) in outputs.items():
        assert type(doc["schema_version"]) is int and doc["schema_version"] == versions()[kind], name


# --- the schemas are not vacuous: every mutation of a real document fails -------------------------------------

def _walk(doc: Any, path: tuple = ()) -> Iterator[tuple[tuple, Any]]:
    """(path, value) of every value in a document; of an array, the first element of each distinct shape."""
    yield path, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _walk(v, (*path, k))
    elif isinstance(doc, list):
        seen = set()
        for i, v in enumerate(doc):
            shape = tuple(sorted(v)) if isinstance(v, dict) else type(v).__name__
            if shape not in seen:
                seen.add(shape)
                yield from _walk(v, (*path, i))


def _key(path: tuple) -> str:
    """`program.waypoints[].view`: the path as docs/json.md writes it."""
    return "".join("[]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


def _at(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def _wrong_type(value: Any) -> Any:
    """A value of another JSON type: text for a number or boolean, a number for text, an array for an object..."""
    if isinstance(value, bool | int | float):
        return json.dumps(value)
    if isinstance(value, str):
        return 0
    if isinstance(value, dict):
        return [value]
    return {}  # for an array and for null


def _accepted(v: Draft202012Validator, doc: Any, optional: set[str]) -> Iterator[str]:
    """Each mutation of `doc` that validates (a removed key of `optional` aside); `doc` is changed in place and
    restored after each."""
    for path, value in list(_walk(doc)):
        if path:
            parent, last = _at(doc, path[:-1]), path[-1]
            parent[last] = _wrong_type(value)
            if v.is_valid(doc):
                yield f"{_key(path)}: {json.dumps(parent[last])[:40]} instead of {json.dumps(value)[:40]}"
            parent[last] = value
            if isinstance(parent, dict):
                items = list(parent.items())
                del parent[last]
                if v.is_valid(doc) and _key(path) not in optional:
                    yield f"{_key(path)} removed"
                parent.clear()
                parent.update(items)  # in its order, as written
        if isinstance(value, dict):
            value["unknown_key"] = 1
            if v.is_valid(doc):
                yield f"{_key(path) or '(top)'}.unknown_key added"
            del value["unknown_key"]


@pytest.mark.parametrize("name", ["plan.json --coverage", "setup_1/plan.json", "setups plan.json", "verify",
                                  "verify, not replayed", "verify setups"])
def test_every_removed_key_wrong_type_and_unknown_key_fails(outputs, registry, name):
    kind, doc = outputs[name]
    doc = json.loads(json.dumps(doc))  # a copy: the other tests read the original
    v = validator(kind, registry)
    assert v.is_valid(doc)
    accepted = list(_accepted(v, doc, OPTIONAL.get(kind, set())))
    assert not accepted, f"{name}: {SCHEMA_FILES[kind]} accepts:\n" + "\n".join(accepted)
    assert v.is_valid(doc), "the mutations restored the document"


def test_named_mutations_fail_for_the_named_reason(outputs, registry):
    """The three kinds of mistake, each reported by the keyword that should catch it."""
    kind, doc = outputs["plan.json"]
    v = validator(kind, registry)
    cases = [({k: x for k, x in doc.items() if k != "views"}, "required"),
             ({**doc, "sensor": {**doc["sensor"], "width": "1280"}}, "type"),
             ({**doc, "cycle": {**doc["cycle"], "total_seconds": 1.0}}, "additionalProperties"),
             ({**doc, "coverage": {**doc["coverage"], "extra": 0.5}}, "unevaluatedProperties"),
             ({**doc, "schema_version": PLAN_SCHEMA_VERSION + 1}, "const")]
    for mutated, keyword in cases:
        errors = list(v.iter_errors(mutated))
        assert errors and keyword in {e.validator for e in errors}, (keyword, [e.message for e in errors])


# --- the schemas' own shape ------------------------------------------------------------------------------------

def _nodes(node: Any, where: str) -> Iterator[tuple[str, dict]]:
    if isinstance(node, dict):
        yield where, node
        for k, v in node.items():
            yield from _nodes(v, f"{where}/{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _nodes(v, f"{where}/{i}")


def _target(ref: str, base: str) -> dict:
    uri, _, pointer = ref.partition("#")
    node = all_schemas()[uri or base]
    for part in filter(None, pointer.split("/")):
        node = node[part]
    return node


def _closed(node: dict) -> bool:
    return node.get("additionalProperties") is False or node.get("unevaluatedProperties") is False


@pytest.mark.parametrize("kind", list(SCHEMA_FILES))
def test_every_property_is_described_and_every_fixed_object_closed(kind):
    schema = load_schema(kind)
    for where, node in _nodes(schema, SCHEMA_FILES[kind]):
        if "/if" in where:
            continue  # an if's properties are a condition on the document, not keys of it
        for name, sub in node.get("properties", {}).items():
            assert str(sub.get("description", "")).strip(), f"{where}/properties/{name}: no description"
        # An object of fixed keys refuses others: itself, or where a $defs entry left open for extension is used.
        is_def = re.search(r"/\$defs/[^/]+$", where) is not None
        if "properties" in node and not is_def:
            assert _closed(node), f"{where}: open to unknown keys"
        if "$ref" in node:
            target = _target(node["$ref"], schema["$id"])
            assert "properties" not in target or _closed(target) or _closed(node), f"{where}: {node['$ref']} left open"


# --- docs/json.md ----------------------------------------------------------------------------------------------

def test_docs_json_md_is_the_generators_output(tmp_path):
    assert DOCS.read_text(encoding="utf-8") == render(), \
        "docs/json.md is stale: python -m vpdrake.schemas.docs --out docs/json.md"
    assert docs_main(["--out", str(tmp_path / "json.md")]) == 0
    assert (tmp_path / "json.md").read_text(encoding="utf-8") == render()
    r = subprocess.run([sys.executable, "-m", "vpdrake.schemas.docs"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout == render()
    assert "python -m vpdrake.schemas.docs --out docs/json.md" in render().split("\n\n")[1]  # said at the top


def test_docs_list_every_key_a_real_output_holds(outputs):
    listed = {kind: {row[0] for row in rows(kind)} for kind in SCHEMA_FILES}
    for name, (kind, doc) in outputs.items():
        missing = {_key(p) for p, _ in _walk(doc) if p and not isinstance(p[-1], int)} - listed[kind]
        assert not missing, f"{name}: docs/json.md lacks {sorted(missing)}"
