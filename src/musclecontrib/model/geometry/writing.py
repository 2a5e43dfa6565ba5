"""Writing geometry documents as the converters in ``tools/`` do: a stable, readable
JSON layout (so that a converter reproduces a packaged file byte for byte).

Part of :mod:`musclecontrib.model.geometry` (see its docstring for frames and vocabulary).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

_INLINE_WIDTH = 120


def _scalar(value: Any) -> str:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write a non-finite number ({value}) to a geometry file")
        return "0.0" if value == 0.0 else repr(value)
    raise TypeError(f"cannot write {type(value).__name__} to a geometry file")


def _is_flat(value: Any) -> bool:
    if isinstance(value, Mapping):
        return all(_is_flat_list(v) or not isinstance(v, (Mapping, list)) for v in value.values())
    return _is_flat_list(value)


def _is_flat_list(value: Any) -> bool:
    return isinstance(value, list) and all(not isinstance(v, (Mapping, list)) for v in value)


def _is_number_list(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)


def _inline(value: Any) -> str:
    if isinstance(value, Mapping):
        items = ", ".join(f"{json.dumps(k, ensure_ascii=False)}: {_inline(v)}" for k, v in value.items())
        return "{" + items + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    return _scalar(value)


def _format(value: Any, indent: int, used: int) -> str:
    """Format ``value`` at nesting ``indent``; ``used`` characters precede it on its line."""
    if not isinstance(value, (Mapping, list)):
        return _scalar(value)
    if _is_number_list(value):
        return _inline(value)
    if _is_flat(value):
        text = _inline(value)
        if used + len(text) <= _INLINE_WIDTH:
            return text
    pad = "  " * indent
    inner = "  " * (indent + 1)
    if isinstance(value, Mapping):
        if not value:
            return "{}"
        items = []
        for key, item in value.items():
            prefix = f"{inner}{json.dumps(key, ensure_ascii=False)}: "
            items.append(prefix + _format(item, indent + 1, len(prefix)))
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if not value:
        return "[]"
    items = [inner + _format(item, indent + 1, len(inner)) for item in value]
    return "[\n" + ",\n".join(items) + "\n" + pad + "]"


def format_geometry_document(doc: Mapping[str, Any]) -> str:
    """Serialise a geometry document as the packaged files are written.

    Deterministic: keys keep the order the converter gives them; short records and
    lists of numbers are written on one line; floats use the shortest repr (the
    converters round them first) and ``-0.0`` is written ``0.0``. The result ends with
    a newline.

    Parameters
    ----------
    doc : Mapping
        The document (JSON-compatible: dicts, lists, str, int, float, bool, None).

    Returns
    -------
    str
        UTF-8 JSON text.
    """
    return _format(doc, 0, 0) + "\n"


def run_converter(
    argv: Sequence[str] | None,
    *,
    description: str,
    convert: Callable[[Path], str],
    default_source: Path,
    default_output: Path,
    source_help: str,
    errors: type[Exception],
) -> int:
    """The command line shared by the converters in ``tools/``: convert ``SOURCE`` and
    write ``--output`` (or, with ``--check``, exit 1 when the committed file differs).

    Returns the exit status: 0 done, 1 out of date, 2 conversion error (``errors``).
    """
    import argparse
    import sys

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("source", nargs="?", type=Path, default=default_source,
                        help=f"{source_help} (default: %(default)s)")  # fmt: skip
    parser.add_argument("--output", type=Path, default=default_output,
                        help="geometry file to write (default: %(default)s)")  # fmt: skip
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 if the output file differs")  # fmt: skip
    args = parser.parse_args(argv)
    try:
        text = convert(args.source)
    except errors as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.is_file() else None
        if current != text:
            print(f"{args.output} differs from the conversion of {args.source}", file=sys.stderr)
            return 1
        print(f"{args.output} is up to date")
        return 0
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text, encoding="utf-8")
    print(f"wrote {args.output} ({len(text.encode('utf-8'))} bytes)")
    return 0
