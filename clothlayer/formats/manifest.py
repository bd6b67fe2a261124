"""The ``dataset.json`` manifest of a bundle: parsing and validation against its JSON Schema.

The schema (``clothlayer/schemas/dataset.schema.json``) is the single description of the
manifest. It is checked here by a small interpreter of the keywords it uses (``type``,
``const``, ``enum``, ``required``, ``properties``, ``additionalProperties``, ``items``,
``minItems``, ``maxItems``, ``minLength``, ``minimum``, ``exclusiveMinimum``, ``anyOf``,
local ``$ref``), so there is no ``jsonschema`` dependency and every error is a
:class:`ValidationError` naming the field path (``sequences[2].fps``). Rules a schema cannot
express (declared parameters, ranges, safe paths) are checked after it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Any

from clothlayer.errors import FormatError, ValidationError
from clothlayer.sequence import ParameterValue, Units, UpAxis

MANIFEST_NAME = "dataset.json"
FORMAT = "clothlayer-dataset"
VERSION = 1


@lru_cache(maxsize=1)
def dataset_schema() -> dict[str, Any]:
    """The manifest's JSON Schema (draft 2020-12), as shipped in ``clothlayer/schemas``."""
    text = resources.files("clothlayer").joinpath("schemas/dataset.schema.json").read_text(
        encoding="utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


def _path_str(path: tuple[str | int, ...]) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out or "(root)"


_PY_TYPES: dict[str, type | tuple[type, ...]] = {
    "string": str, "object": dict, "array": list, "boolean": bool, "null": type(None)}


def _type_ok(value: Any, kind: str) -> bool:
    """JSON Schema ``type``: booleans are not numbers, floats are not integers."""
    if kind in ("number", "integer"):
        allowed = int if kind == "integer" else (int, float)
        return isinstance(value, allowed) and not isinstance(value, bool)
    return isinstance(value, _PY_TYPES[kind])


class _SchemaChecker:
    """Check a JSON value against the subset of JSON Schema the manifest schema uses."""

    def __init__(self, root: dict[str, Any], file: str) -> None:
        self.root = root
        self.file = file

    def fail(self, message: str, path: tuple[str | int, ...], value: Any = None
             ) -> ValidationError:
        return ValidationError(message, file=self.file, field=_path_str(path), value=value)

    def resolve(self, schema: dict[str, Any]) -> dict[str, Any]:
        while "$ref" in schema:
            ref = schema["$ref"]
            if not ref.startswith("#/"):
                raise ValueError(f"only local $ref is supported: {ref}")
            node: Any = self.root
            for key in ref[2:].split("/"):
                node = node[key]
            schema = {**node, **{k: v for k, v in schema.items() if k != "$ref"}}
        return schema

    def check(self, value: Any, schema: dict[str, Any], path: tuple[str | int, ...]) -> None:
        schema = self.resolve(schema)
        if "anyOf" in schema:
            for option in schema["anyOf"]:
                try:
                    self.check(value, option, path)
                    break
                except ValidationError:
                    continue
            else:
                raise self.fail(f"must be {schema.get('description', 'of an allowed form')}",
                                path, value)
        if "const" in schema and (value != schema["const"] or type(value) is bool):
            raise self.fail(f"must be {schema['const']!r}", path, value)
        if "enum" in schema and value not in schema["enum"]:
            raise self.fail(f"must be one of {schema['enum']}", path, value)
        kind = schema.get("type")
        if kind is not None and not _type_ok(value, kind):
            raise self.fail(f"must be a{'n' if kind[0] in 'aeiou' else ''} {kind}", path,
                            value)
        if isinstance(value, str) and len(value) < schema.get("minLength", 0):
            raise self.fail("must not be empty", path, value)
        if _type_ok(value, "number"):
            if "minimum" in schema and value < schema["minimum"]:
                raise self.fail(f"must be at least {schema['minimum']}", path, value)
            if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
                raise self.fail(f"must be greater than {schema['exclusiveMinimum']}", path,
                                value)
        if isinstance(value, list):
            if len(value) < schema.get("minItems", 0):
                raise self.fail(f"needs at least {schema['minItems']} items", path,
                                len(value))
            if "maxItems" in schema and len(value) > schema["maxItems"]:
                raise self.fail(f"allows at most {schema['maxItems']} items", path,
                                len(value))
            if "items" in schema:
                for i, item in enumerate(value):
                    self.check(item, schema["items"], (*path, i))
        if isinstance(value, dict):
            for key in schema.get("required", []):
                if key not in value:
                    raise self.fail("missing required key", (*path, key))
            props = schema.get("properties", {})
            extra = schema.get("additionalProperties", True)
            for key, item in value.items():
                if key in props:
                    self.check(item, props[key], (*path, key))
                elif extra is False:
                    raise self.fail(f"unknown key {key!r} (allowed: {sorted(props)})",
                                    (*path, key))
                elif isinstance(extra, dict):
                    self.check(item, extra, (*path, key))


def validate_against_schema(value: Any, *, file: str = MANIFEST_NAME) -> None:
    """Check a parsed manifest against ``dataset.schema.json``.

    Raises
    ------
    ValidationError
        Naming the first offending field path (``sequences[2].fps``).
    """
    schema = dataset_schema()
    _SchemaChecker(schema, file).check(value, schema, ())


@dataclass(frozen=True)
class ParameterSpec:
    """A declared semantic parameter."""

    description: str = ""
    range: tuple[float, float] | None = None
    size: int | None = None


@dataclass(frozen=True)
class SequenceEntry:
    """One ``sequences[i]`` entry, with the dataset defaults applied."""

    name: str
    clothing: str
    body: str
    units: Units
    up_axis: UpAxis
    fps: float | None
    rest_mesh: str | None = None
    parameters: dict[str, ParameterValue] = field(default_factory=dict)


@dataclass(frozen=True)
class Manifest:
    """A validated ``dataset.json``."""

    name: str | None
    sequences: tuple[SequenceEntry, ...]
    parameters: dict[str, ParameterSpec] = field(default_factory=dict)
    description: str = ""


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise FormatError("duplicate key in JSON object", file=MANIFEST_NAME, field=key)
        out[key] = value
    return out


def _no_constant(name: str) -> Any:
    raise FormatError(f"{name} is not valid JSON (use a finite number)", file=MANIFEST_NAME,
                      value=name)


def parse_manifest(data: bytes, *, file: str = MANIFEST_NAME) -> Manifest:
    """Parse and validate ``dataset.json``.

    Parameters
    ----------
    data : bytes
        The manifest's UTF-8 text.
    file : str
        Name for error messages.

    Raises
    ------
    FormatError
        Not UTF-8, not JSON (the message gives line and column), duplicate keys, NaN.
    ValidationError
        Schema violations and rule violations, naming the field path.
    """
    try:
        raw = json.loads(data.decode("utf-8-sig"), object_pairs_hook=_no_duplicates,
                         parse_constant=_no_constant)
    except UnicodeDecodeError as exc:
        raise FormatError(f"not UTF-8 text (byte {exc.start})", file=file) from exc
    except json.JSONDecodeError as exc:
        raise FormatError(f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}",
                          file=file, value=f"line {exc.lineno}, column {exc.colno}") from exc
    except FormatError as exc:
        raise FormatError(exc.message, file=file, field=exc.field, value=exc.value) from exc
    validate_against_schema(raw, file=file)
    declared = {
        key: ParameterSpec(
            spec.get("description", ""),
            (float(spec["range"][0]), float(spec["range"][1])) if "range" in spec else None,
            spec.get("size"))
        for key, spec in raw.get("parameters", {}).items()
    }
    for key, spec in declared.items():
        if spec.range is not None and not spec.range[0] <= spec.range[1]:
            raise ValidationError("range must be [lo, hi] with lo <= hi", file=file,
                                  field=f"parameters.{key}.range", value=list(spec.range))
    entries: list[SequenceEntry] = []
    names: set[str] = set()
    for i, seq in enumerate(raw["sequences"]):
        where = f"sequences[{i}]"
        if seq["name"] in names:
            raise ValidationError("sequence names must be unique", file=file,
                                  field=f"{where}.name", value=seq["name"])
        names.add(seq["name"])
        for key in ("clothing", "body", "rest_mesh"):
            if key in seq:
                check_bundle_path(seq[key], file=file, field=f"{where}.{key}")
        if "rest_mesh" in seq and not seq["clothing"].lower().endswith(".pc2"):
            raise ValidationError("rest_mesh is only for .pc2 clothing caches", file=file,
                                  field=f"{where}.rest_mesh", value=seq["rest_mesh"])
        params = _check_parameters(seq.get("parameters", {}), declared, file, where,
                                   first=entries[0].parameters if entries else None)
        entries.append(SequenceEntry(
            name=seq["name"], clothing=seq["clothing"], body=seq["body"],
            units=seq.get("units", raw.get("units", "m")),
            up_axis=seq.get("up_axis", raw.get("up_axis", "z")),
            fps=float(seq.get("fps", raw.get("fps"))) if "fps" in seq or "fps" in raw else None,
            rest_mesh=seq.get("rest_mesh"), parameters=params,
        ))
    return Manifest(raw.get("name"), tuple(entries), declared, raw.get("description", ""))


def check_bundle_path(path: str, *, file: str, field: str) -> str:
    """Refuse a bundle path that is absolute or leaves the bundle (``..``)."""
    posix = path.replace("\\", "/")
    if posix.startswith("/") or (len(posix) > 1 and posix[1] == ":"):
        raise ValidationError("paths must be relative to the bundle", file=file, field=field,
                              value=path)
    if ".." in posix.split("/"):
        raise ValidationError("paths must stay inside the bundle (no '..')", file=file,
                              field=field, value=path)
    return posix


def _check_parameters(values: dict[str, Any], declared: dict[str, ParameterSpec], file: str,
                      where: str, first: dict[str, ParameterValue] | None
                      ) -> dict[str, ParameterValue]:
    expected = set(declared) if declared else (set(first) if first is not None else None)
    if expected is not None:
        for key in sorted(expected - set(values)):
            raise ValidationError("missing parameter (every sequence gives the same ones)",
                                  file=file, field=f"{where}.parameters.{key}")
        for key in sorted(set(values) - expected):
            raise ValidationError(
                f"unknown parameter (declared: {sorted(expected)})", file=file,
                field=f"{where}.parameters.{key}", value=values[key])
    out: dict[str, ParameterValue] = {}
    for key, value in values.items():
        fld = f"{where}.parameters.{key}"
        vec = [float(v) for v in value] if isinstance(value, list) else None
        spec = declared.get(key)
        ref = first.get(key) if first is not None else None
        if spec is not None and spec.size is not None and (vec is None or len(vec) != spec.size):
            raise ValidationError(f"must be a list of {spec.size} numbers", file=file,
                                  field=fld, value=value)
        if spec is not None and spec.size is None and vec is not None:
            raise ValidationError("must be a number (declared without size)", file=file,
                                  field=fld, value=value)
        if ref is not None and isinstance(ref, list) != (vec is not None) or (
                vec is not None and isinstance(ref, list) and len(ref) != len(vec)):
            raise ValidationError("must have the same shape in every sequence", file=file,
                                  field=fld, value=value)
        numbers = vec if vec is not None else [float(value)]
        if spec is not None and spec.range is not None:
            lo, hi = spec.range
            if any(not lo <= x <= hi for x in numbers):
                raise ValidationError(f"outside the declared range [{lo}, {hi}]", file=file,
                                      field=fld, value=value)
        if not all(math.isfinite(x) for x in numbers):
            raise ValidationError("must be finite", file=file, field=fld, value=value)
        out[key] = vec if vec is not None else float(value)
    return out
