"""The property label schema (schemas/properties.yaml): load, validate, encode and decode labels.

Every label stored carries the schema's version and content hash, so labels made under a different
schema are never silently mixed with these.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import yaml

from clothcli.errors import LabelError, SchemaError

SUPPORTED_SCHEMA_VERSIONS = (1,)
KINDS = ("ordinal", "categorical", "binary")
DEFAULT_SCHEMA_PATH = Path(__file__).resolve().parent.parent / "schemas" / "properties.yaml"
SCHEMA_ENV = "CLOTHCLI_SCHEMA"  # another schema file for every command (labels carry its hash)


@dataclass(frozen=True)
class PropertyClass:
    index: int
    key: str
    name: str
    example: str | None


@dataclass(frozen=True)
class Property:
    key: str
    name: str
    kind: str
    classes: tuple[PropertyClass, ...]

    @property
    def n_classes(self) -> int:
        return len(self.classes)

    @property
    def chance(self) -> float:
        return 1.0 / len(self.classes)

    def class_keys(self) -> list[str]:
        return [c.key for c in self.classes]

    def parse_value(self, text: str) -> int:
        """A class index from an index, a class key or a class name (case and separators ignored)."""
        raw = text.strip()
        if raw.lstrip("-").isdigit():
            index = int(raw)
            if 0 <= index < self.n_classes:
                return index
        else:
            wanted = _norm(raw)
            for c in self.classes:
                if wanted in (_norm(c.key), _norm(c.name)):
                    return c.index
        allowed = ", ".join(f"{c.index}={c.key}" for c in self.classes)
        raise LabelError(f"{self.key}: {text!r} is not a class; allowed: {allowed}")


@dataclass(frozen=True)
class Schema:
    version: int
    properties: tuple[Property, ...]
    content_hash: str
    path: str

    def keys(self) -> list[str]:
        return [p.key for p in self.properties]

    def get(self, key: str) -> Property:
        for p in self.properties:
            if p.key == key:
                return p
        raise LabelError(f"unknown property {key!r}; properties: {', '.join(self.keys())}")

    def resolve_key(self, text: str) -> Property:
        """A property from its key or a unique prefix of it (`textile` → textile_type)."""
        wanted = _norm(text)
        exact = [p for p in self.properties if _norm(p.key) == wanted or _norm(p.name) == wanted]
        if exact:
            return exact[0]
        matches = [p for p in self.properties if _norm(p.key).startswith(wanted)]
        if len(matches) == 1:
            return matches[0]
        if not matches:
            raise LabelError(f"unknown property {text!r}; properties: {', '.join(self.keys())}")
        names = ", ".join(p.key for p in matches)
        raise LabelError(f"property {text!r} is ambiguous: {names}")

    def parse_assignments(self, items: list[str]) -> dict[str, int]:
        """`thickness=2 textile=denim` → {property key: class index}."""
        labels: dict[str, int] = {}
        for item in items:
            if "=" not in item:
                raise LabelError(f"{item!r} is not PROPERTY=VALUE; properties: {', '.join(self.keys())}")
            key_text, value_text = item.split("=", 1)
            prop = self.resolve_key(key_text)
            labels[prop.key] = prop.parse_value(value_text)
        return labels

    def class_name(self, key: str, index: int) -> str:
        return self.get(key).classes[index].name

    def tag(self) -> dict[str, object]:
        """What travels with every label and model: version and content hash."""
        return {"schema_version": self.version, "schema_hash": self.content_hash}


def _norm(text: str) -> str:
    return "".join(ch for ch in text.lower() if ch.isalnum())


def load_schema(path: str | Path | None = None) -> Schema:
    """Load and validate a schema file; every problem is a SchemaError naming the file and the field.

    With no path: $CLOTHCLI_SCHEMA if set, else the packaged schemas/properties.yaml.
    """
    if path is None:
        path = os.environ.get(SCHEMA_ENV) or DEFAULT_SCHEMA_PATH
    schema_path = Path(path)
    return _load_schema_cached(str(schema_path.resolve()))


@lru_cache(maxsize=8)
def _load_schema_cached(path: str) -> Schema:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise SchemaError(f"cannot read schema {path}: {exc.strerror}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}" if where is not None else ""
        raise SchemaError(f"schema {path} is not valid YAML{at}") from None
    return parse_schema(doc, path)


def parse_schema(doc: object, path: str = "<schema>") -> Schema:
    if not isinstance(doc, dict):
        raise SchemaError(f"schema {path}: expected a mapping at the top level")
    version = doc.get("version")
    if isinstance(version, bool) or version not in SUPPORTED_SCHEMA_VERSIONS:
        raise SchemaError(
            f"schema {path}: unknown schema version {version!r} (this clothcli reads {SUPPORTED_SCHEMA_VERSIONS})"
        )
    raw_props = doc.get("properties")
    if not isinstance(raw_props, list) or not raw_props:
        raise SchemaError(f"schema {path}: 'properties' must be a non-empty list")
    props: list[Property] = []
    seen: set[str] = set()
    for i, rp in enumerate(raw_props):
        where = f"schema {path}: properties[{i}]"
        if not isinstance(rp, dict):
            raise SchemaError(f"{where}: expected a mapping")
        key, name, kind, classes = rp.get("key"), rp.get("name"), rp.get("kind"), rp.get("classes")
        if not isinstance(key, str) or not key:
            raise SchemaError(f"{where}: 'key' must be a non-empty string")
        if name is not None and not isinstance(name, str):
            raise SchemaError(f"{where} ({key}): 'name' must be a string")
        if key in seen:
            raise SchemaError(f"{where}: duplicate key {key!r}")
        seen.add(key)
        if kind not in KINDS:
            raise SchemaError(f"{where} ({key}): 'kind' must be one of {', '.join(KINDS)}")
        if not isinstance(classes, list) or len(classes) < 2:
            raise SchemaError(f"{where} ({key}): 'classes' must list at least two classes")
        if kind == "binary" and len(classes) != 2:
            raise SchemaError(f"{where} ({key}): a binary property has exactly two classes")
        parsed = []
        for j, rc in enumerate(classes):
            if not isinstance(rc, dict) or not isinstance(rc.get("key"), str) or not isinstance(rc.get("name"), str):
                raise SchemaError(f"{where} ({key}).classes[{j}]: needs string 'key' and 'name'")
            if any(_norm(c.key) == _norm(rc["key"]) for c in parsed):
                raise SchemaError(f"{where} ({key}).classes[{j}]: duplicate class key {rc['key']!r}")
            example = rc.get("example")
            parsed.append(PropertyClass(j, rc["key"], rc["name"], None if example is None else str(example)))
        props.append(Property(key, str(name or key), kind, tuple(parsed)))
    canonical = json.dumps(
        {"version": version, "properties": [[p.key, p.kind, [c.key for c in p.classes]] for p in props]},
        sort_keys=True,
    )
    content_hash = hashlib.sha256(canonical.encode()).hexdigest()[:16]
    return Schema(int(version), tuple(props), content_hash, path)
