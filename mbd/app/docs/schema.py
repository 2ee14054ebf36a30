"""The JSON schema of the description (``generated/description.json``), derived from the dataclasses that
serialise it (codegen.description and the schedule and layout it holds): field names, types and which
fields may be left out follow the code, and each field's trailing comment in its class is its description.
A test validates the committed description against it."""
from __future__ import annotations

import dataclasses
import inspect
import json
import re
import typing

from mbd.app.docs.md import GENERATED
from mbd.codegen import description as d

_NUMBER = {"oneOf": [{"type": "number"}, {"enum": ["inf", "-inf", "nan"]}],
           "description": "a number; infinities and NaN as strings (JSON has none)"}
_COMMENT = re.compile(r"^\s+(\w+)\s*:[^#]*#\s*(.+)$")


def _comments(cls) -> dict[str, str]:
    """Each field's trailing comment in the class body."""
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    return {m.group(1): m.group(2).strip() for line in src.splitlines() if (m := _COMMENT.match(line))}


def _type(tp, defs: dict) -> dict:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        _define(tp, defs)
        return {"$ref": f"#/$defs/{tp.__name__}"}
    if tp is str:
        return {"type": "string"}
    if tp is bool:
        return {"type": "boolean"}
    if tp is int:
        return {"type": "integer"}
    if tp is float:
        return dict(_NUMBER)
    if tp is dict or origin is dict:
        values = _type(args[1], defs) if args else {}
        return {"type": "object", "additionalProperties": values} if values else {"type": "object"}
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": "array", "items": _type(args[0], defs)}
        return {"type": "array", "prefixItems": [_type(a, defs) for a in args], "minItems": len(args),
                "maxItems": len(args)}
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        return {"anyOf": [_type(a, defs) for a in args]}
    raise TypeError(f"no JSON schema for the description field type {tp!r}: extend mbd.app.docs.schema._type")


def _define(cls, defs: dict) -> None:
    if cls.__name__ in defs:
        return
    defs[cls.__name__] = {}          # placeholder: recursion stops here
    hints, notes = typing.get_type_hints(cls), _comments(cls)
    props, required = {}, []
    for f in dataclasses.fields(cls):
        prop = _type(hints[f.name], defs)
        if f.name in notes:
            prop = {**prop, "description": notes[f.name]}
        props[f.name] = prop
        has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
        # a field with a default is written all the same (asdict), except an empty Layout.kinds
        if not has_default or f.default not in ((), None):
            required.append(f.name)
    doc = cls.__doc__ or ""
    doc = "" if doc.startswith(f"{cls.__name__}(") else doc      # dataclasses' own signature docstring
    defs[cls.__name__] = {"type": "object", "description": " ".join(doc.split()), "properties": props,
                          "required": required, "additionalProperties": False}


def schema() -> dict:
    defs: dict = {}
    top = _type(d.SystemDesc, defs)
    root = dict(defs.pop("SystemDesc"))
    root["properties"] = {**root["properties"], "description_hash": {
        "type": "string", "description": "SHA-256 of the rest of the document (sorted keys): a hand edit is refused"}}
    root["required"] = [*root["required"], "description_hash"]
    assert top == {"$ref": "#/$defs/SystemDesc"}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "generated/description.json",
            **root, "$defs": dict(sorted(defs.items()))}


def schema_json() -> str:
    return json.dumps(schema(), indent=1, sort_keys=False) + "\n"


def page() -> str:
    out = [GENERATED, "", "# The description's JSON schema", "",
           "`make codegen` writes `generated/description.json`: the contract every later stage reads (schedule and "
           "tick, signal tables with units and valid ranges, parameters with kinds and defaults in order, folded "
           "switches, status bits, each closed loop's layout). Its schema below is derived from the dataclasses "
           "that write it (`codegen/description.py`, `mbd/core/schedule.py`, `mbd/core/compose.py`), and the "
           "committed description is validated against it in the tests. The same schema as a file: "
           "[description.schema.json](description.schema.json).", "", "```json", schema_json().rstrip(), "```"]
    return "\n".join(out) + "\n"
