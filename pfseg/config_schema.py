"""The configuration reference made from the schema: ``pfseg config show --schema`` and docs/configuration.md."""

from __future__ import annotations

import dataclasses
from typing import get_type_hints

import yaml

from .config import SECTIONS, Config, _type_name, choices_of, config_to_dict


def describe_schema() -> str:
    """Human-readable list of every key with its default and allowed values."""
    lines = []
    for name, cls in SECTIONS.items():
        lines.append(f"{name}:")
        for f in dataclasses.fields(cls):
            meta = f.metadata
            allowed = ""
            if choices_of(meta):
                allowed = f" [{'|'.join(choices_of(meta))}]"
            elif meta.get("range", (None, None)) != (None, None):
                lo, hi = meta["range"]
                allowed = f" [{lo}..{hi}]"
            lines.append(f"  {f.name}: {f.default!r}{allowed}  # {meta.get('doc', '')}")
    return "\n".join(lines)


def _allowed(cls, f) -> str:
    """What a key accepts, for the reference: its choices, its range, or its type."""
    meta = f.metadata
    if choices_of(meta):
        return ", ".join(f"`{c}`" for c in choices_of(meta))
    words = ", ".join(f"`{k}`" for k in meta.get("keywords", ()))
    lo, hi = meta.get("range", (None, None))
    if lo is not None or hi is not None:
        left = "(" if meta.get("lo_open") else "["
        return f"{left}{lo}, {hi}]" + (f" or {words}" if words else "")
    tp = get_type_hints(cls)[f.name]
    optional = type(None) in getattr(tp, "__args__", ())
    base = next((a for a in getattr(tp, "__args__", (tp,)) if a is not type(None)), tp)
    name = "a pair of numbers [lo, hi]" if base is tuple else _type_name(base)
    return name + (" or `null`" if optional else "")


def schema_markdown() -> str:
    """The configuration reference (docs/configuration.md): every section and key, default, allowed values, meaning."""
    lines = [
        "# Configuration reference",
        "",
        "Generated from the schema in `pfseg/config.py` by `make docs` (`pfseg config show --schema --markdown`);",
        "a test fails when this file is out of date. Every key can be set in a YAML file (`-c FILE`) or with",
        "`--set section.key=value`; unknown keys, wrong types and out-of-range values are errors naming the key.",
        "",
    ]
    for name, cls in SECTIONS.items():
        lines += [f"## `{name}`", "", "| key | default | allowed | meaning |", "|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            meta = f.metadata
            default = yaml.safe_dump(config_to_dict(Config())[name][f.name], default_flow_style=True).strip()
            default = default.removesuffix("\n...").strip()
            doc = meta.get("doc", "").replace("|", "\\|")
            lines.append(f"| `{f.name}` | `{default}` | {_allowed(cls, f)} | {doc} |")
        lines.append("")
    return "\n".join(lines)
