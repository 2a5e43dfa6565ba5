"""MkDocs hooks of the documentation site (``mkdocs.yml``: ``hooks:``).

Three jobs, all at build time, nothing generated is committed:

- ``docs/reference/cli.md``: the line ``<!-- cli-reference -->`` is replaced by the
  command-line reference that ``tools/cli_reference.py`` writes from the click command group of
  this tree's ``src/`` (run in a subprocess, so ``mkdocs serve`` picks up edits).
- Links from a page to a file outside ``docs/`` (``src/...``, ``benchmarks/...``,
  ``../shared/METHOD.md``) cannot be pages of the site: they are rewritten to the
  link's text followed by the file's path from the project root, as code. A target
  inside the repository that does not exist is a warning, so ``--strict`` fails on
  it, as it does (through MkDocs' own validation) on a broken link inside the site.
  Targets outside the repository (``../shared/``, the reference data) are not checked:
  they are not part of a clone.
- Lists written as GitHub renders them (the pages are read on GitHub too) are made
  lists for Python-Markdown: a list right after a paragraph line gets the blank line
  Python-Markdown needs, and nested items indented by 2 spaces are re-indented by 4
  per level (their continuation lines move with them). Code blocks are left alone.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError
from mkdocs.plugins import get_plugin_logger

log = get_plugin_logger("musclecontrib")

CLI_PAGE = "reference/cli.md"
CLI_MARKER = "<!-- cli-reference -->"

# Fenced code blocks and inline code spans: links are not looked for inside them.
_CODE = re.compile(r"(?ms)^[ \t]*(`{3,}|~{3,})[^\n]*\n.*?^[ \t]*\1[ \t]*$|(`+)(?!`).+?(?<!`)\2(?!`)")
# Inline links and images: [text](target "title") / ![alt](target).
_LINK = re.compile(r"(!?)\[([^\]]*)\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")

_ITEM = re.compile(r"^(?P<indent>[ ]*)(?:[-*+]|(?P<number>\d+)[.)])[ \t]+\S")
_FENCE = re.compile(r"^[ \t]*(`{3,}|~{3,})")

_cli_markdown: str | None = None


def on_pre_build(config: Any) -> None:
    """Forget the CLI reference of the previous build (``mkdocs serve``)."""
    global _cli_markdown
    _cli_markdown = None


def _root(config: Any) -> Path:
    return Path(config.config_file_path).resolve().parent


def _cli_reference(config: Any) -> str:
    """The Markdown that ``tools/cli_reference.py`` prints for this tree's ``src/``."""
    global _cli_markdown
    if _cli_markdown is None:
        root = _root(config)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(root / "src"), env.get("PYTHONPATH")]))
        done = subprocess.run(
            [sys.executable, str(root / "tools" / "cli_reference.py")],
            cwd=root,
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        if done.returncode != 0:
            raise PluginError(f"tools/cli_reference.py failed (exit {done.returncode}): {done.stderr.strip()}")
        _cli_markdown = done.stdout
    return _cli_markdown


def _outside_link(match: re.Match[str], page_dir: Path, docs_dir: Path, root: Path, page: str) -> str:
    bang, text, target = match.group(1), match.group(2), match.group(3)
    if _SCHEME.match(target) or target.startswith(("#", "/")):
        return match.group(0)
    path_part = target.split("#", 1)[0].split("?", 1)[0]
    if not path_part:
        return match.group(0)
    resolved = Path(os.path.normpath(page_dir / path_part))
    if resolved == docs_dir or docs_dir in resolved.parents:
        return match.group(0)  # a link inside the site: MkDocs validates it
    shown = Path(os.path.relpath(resolved, root)).as_posix()
    inside_repo = root in resolved.parents
    if inside_repo and not resolved.exists():
        log.warning("%s: link to '%s' (%s): no such file in the repository", page, target, shown)
    label = text.strip().strip("`")
    if bang:
        return f"*{text or 'image'}* (`{shown}`)"
    if not label or label in (shown, target, path_part):
        return f"`{shown}`"
    return f"{text} (`{shown}`)"


def _rewrite_outside_links(markdown: str, page_path: Path, docs_dir: Path, root: Path, page: str) -> str:
    """``markdown`` with the links that leave ``docs_dir`` as text (code left alone)."""
    code = [m.span() for m in _CODE.finditer(markdown)]

    def replace(match: re.Match[str]) -> str:
        start = match.start()
        if any(a <= start < b for a, b in code):  # a link written inside code
            return match.group(0)
        return _outside_link(match, page_path.parent, docs_dir, root, page)

    return _LINK.sub(replace, markdown)


def _github_lists(markdown: str) -> str:
    """GitHub-style lists (no blank line before, 2-space nesting) as Python-Markdown's."""
    out: list[str] = []
    fence: str | None = None
    stack: list[int] = []  # original indents of the open items, outermost first
    shift = 0  # how far the current item (and so its continuation lines) moved right
    previous = ""
    for line in markdown.split("\n"):
        if fence is not None:  # inside a fenced block: moved with its item, else as is
            closing = _FENCE.match(line)
            if closing and closing.group(1)[0] == fence[0] and len(closing.group(1)) >= len(fence):
                fence = None
            out.append(" " * shift + line if shift and line.strip() else line)
            previous = line
            continue
        opened = _FENCE.match(line)
        item = None if opened else _ITEM.match(line)
        if item and not stack and previous.strip() and item.group("number") not in (None, "1"):
            item = None  # as on GitHub: only "1." starts an ordered list inside a paragraph
        if not line.strip():
            pass
        elif item:
            indent = len(item.group("indent"))
            if not stack and previous.strip():
                out.append("")  # a list right after a paragraph line
            while stack and stack[-1] > indent:
                stack.pop()
            if stack and stack[-1] == indent:
                stack.pop()  # a sibling
            stack.append(indent)
            shift = 4 * (len(stack) - 1) - indent
            line = " " * (4 * (len(stack) - 1)) + line.lstrip(" ")
        elif stack and (line.startswith(" ") or (previous.strip() and not opened)):
            if shift > 0:
                line = " " * shift + line  # a continuation line of the item
        else:
            stack, shift = [], 0  # the list ended
        if opened:
            fence = opened.group(1)
        out.append(line)
        previous = line
    return "\n".join(out)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Fill the CLI reference and rewrite the links that leave ``docs/``."""
    if page.file.src_uri == CLI_PAGE:
        if CLI_MARKER not in markdown:
            raise PluginError(f"{CLI_PAGE}: the line {CLI_MARKER} is missing")
        markdown = markdown.replace(CLI_MARKER, _cli_reference(config))
    if page.file.abs_src_path is None:
        return markdown
    docs_dir = Path(config.docs_dir).resolve()
    markdown = _github_lists(markdown)
    return _rewrite_outside_links(
        markdown, Path(page.file.abs_src_path).resolve(), docs_dir, _root(config), page.file.src_uri
    )
