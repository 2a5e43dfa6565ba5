"""Griffe extension of the documentation site: Sphinx roles in docstrings as links.

The package's docstrings cross-reference with Sphinx roles (``:func:`~a.b.f```,
``:class:`Trial```, ``:mod:`musclecontrib.io```), which mkdocstrings would print as
literal text. This extension (``mkdocs.yml``: the python handler's ``extensions``)
rewrites each role, before the docstrings are parsed, to an inline code span that
links to the object's entry in the API reference:

- the target is resolved as Sphinx would: a full dotted path, or a name looked up in
  the scope of the documented object (its module's imports and members); an alias
  (a name re-exported by a package) links to the object it names;
- ``~`` shows only the last component; ``title <target>`` shows the title;
- a target that does not resolve to an object of the package (``xarray.Dataset``,
  a private helper) stays plain code, without a link.

It also writes reST definition lists (a short term line, then its definition indented
by four spaces, outside the numpy sections whose items have that very form, such as
Parameters) as Markdown definition lists (the ``def_list`` extension), which would
otherwise run together into one paragraph.

The link is an *optional* cross-reference of mkdocs-autorefs: an object that resolves
but has no entry in the site (no docstring, so not rendered) is shown as code instead
of failing the strict build. The site's own Markdown links are not affected: those
are validated strictly by MkDocs and autorefs.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

# :role:`target`, :role:`~target`, :role:`title <target>`, :py:role:`...`
_ROLE = re.compile(r":(?:py:)?(?P<role>[a-z]+):`(?P<body>[^`]+)`")
_TITLED = re.compile(r"^(?P<title>.*?)\s*<(?P<target>[^<>]+)>$")
# numpy sections whose items are "name\n    description": left to griffe's parser.
_ITEM_SECTIONS = {
    "parameters",
    "other parameters",
    "params",
    "arguments",
    "args",
    "returns",
    "yields",
    "receives",
    "raises",
    "warns",
    "warnings",
    "attributes",
    "methods",
    "classes",
    "functions",
    "modules",
    "type aliases",
}
_UNDERLINE = re.compile(r"^\s*-{3,}\s*$")
_PYTHON_ROLES = {"func", "meth", "class", "mod", "attr", "data", "obj", "exc", "const", "type"}


def _find(collection: Any, path: str) -> Any | None:
    """The object at a dotted path of the loaded packages, or None."""
    try:
        found = collection.get_member(path)
    except (KeyError, ValueError, AttributeError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None
    if isinstance(found, griffe.Alias):
        try:
            return found.final_target
        except (griffe.AliasResolutionError, griffe.CyclicAliasError):
            return None
    return found


def _definition_lists(text: str) -> str:
    """reST definition lists (outside item sections) as Markdown ``def_list`` items."""
    lines = text.split("\n")
    out: list[str] = []
    section = None
    i = 0
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if line.strip() and _UNDERLINE.match(nxt):
            section = line.strip().lower()
        is_term = (
            section not in _ITEM_SECTIONS
            and line.strip()
            and not line[0].isspace()
            and len(line) <= 60
            and not _UNDERLINE.match(line)
            and nxt.startswith("    ")
            and not nxt.startswith("     ")
            and (i == 0 or not lines[i - 1].strip() or lines[i - 1].startswith("    "))
        )
        if not is_term:
            out.append(line)
            i += 1
            continue
        if out and out[-1].strip():
            out.append("")
        out.append(line)
        i += 1
        first = True
        while i < len(lines) and lines[i].startswith("    "):
            out.append((":   " if first else "    ") + lines[i][4:])
            first = False
            i += 1
    return "\n".join(out)


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx cross-reference roles of every docstring of a package."""

    def __init__(self, package: str = "musclecontrib") -> None:
        super().__init__()
        self.package = package

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        if pkg.name != self.package:
            return
        self._visit(pkg, loader.modules_collection, set())

    def _visit(self, obj: griffe.Object, collection: Any, seen: set[str]) -> None:
        if obj.path in seen:
            return
        seen.add(obj.path)
        if obj.docstring is not None:
            text = _definition_lists(obj.docstring.value)
            obj.docstring.value = self._rewrite(text, obj, collection)
        for member in obj.members.values():
            if isinstance(member, griffe.Alias):  # documented where it is defined
                continue
            self._visit(member, collection, seen)

    def _resolve(self, target: str, scope: griffe.Object, collection: Any) -> Any | None:
        target = target.lstrip(".")
        if target.startswith(self.package + ".") or target == self.package:
            return _find(collection, target)
        head, _, rest = target.partition(".")
        here: griffe.Object | None = scope
        while here is not None:  # the scope of the object, then of its parents
            try:
                full = here.resolve(head)
            except (griffe.NameResolutionError, AttributeError, KeyError):
                full = None
            if full:
                return _find(collection, f"{full}.{rest}" if rest else full)
            here = here.parent
        return None

    def _rewrite(self, text: str, scope: griffe.Object, collection: Any) -> str:
        def replace(match: re.Match[str]) -> str:
            role, body = match.group("role"), match.group("body").strip()
            titled = _TITLED.match(body)
            if titled:
                title, target = titled.group("title"), titled.group("target")
            else:
                target = body
                title = body.lstrip("~").split(".")[-1] if body.startswith("~") else body.lstrip(".")
            target = target.lstrip("~")
            code = f"<code>{html.escape(title)}</code>"
            if role not in _PYTHON_ROLES:
                return f"`{title}`"
            found = self._resolve(target, scope, collection)
            if found is None or not found.path.startswith(self.package):
                return f"`{title}`"
            return f'<autoref identifier="{html.escape(found.path)}" optional>{code}</autoref>'

        return _ROLE.sub(replace, text)
