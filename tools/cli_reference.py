"""Write the command-line reference (Markdown) from the click command group itself.

The documentation site's page ``docs/reference/cli.md`` is filled by this script at
build time (``tools/mkdocs_hooks.py`` runs it), so the reference always lists the
options, help texts and defaults that ``musclecontrib COMMAND --help`` shows. Only
click's public command API is used (``list_commands``, ``get_command``, ``get_params``,
``get_help_record``), on the group :data:`musclecontrib.cli.app`.

Usage, from the project root::

    python tools/cli_reference.py                 # print the Markdown
    python tools/cli_reference.py --output cli.md  # write it to a file
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

# "[default: x]", "[required]", "[env var: X]" ... that click appends to a help text.
_EXTRA = re.compile(r"\s*\[((?:default|required|env var)[^\]]*)\]\s*$")
_MARKDOWN_SPECIAL = re.compile(r"([\\`*_\[\]|#])")


def _literal(text: str) -> str:
    """Text as Markdown shows it literally (``<`` and ``>`` as entities: Python-Markdown
    does not take ``\\<`` as an escape)."""
    text = _MARKDOWN_SPECIAL.sub(r"\\\1", text)
    return text.replace("<", "&lt;").replace(">", "&gt;")


def _escape(text: str) -> str:
    """Text as Markdown shows it literally, on one line (for a table cell)."""
    return _literal(" ".join(text.split()))


def _code(text: str) -> str:
    """An inline code span that may sit in a table cell."""
    return "`" + text.replace("|", "\\|") + "`"


def _split_extras(help_text: str) -> tuple[str, list[str]]:
    """The help text and the bracketed notes click appended (default, required)."""
    extras: list[str] = []
    while True:
        match = _EXTRA.search(help_text)
        if match is None:
            return help_text.strip(), extras[::-1]
        extras.append(match.group(1))
        help_text = help_text[: match.start()]


def _paragraphs(text: str) -> str:
    """A docstring-style help as Markdown paragraphs (lines of a paragraph joined)."""
    blocks = [" ".join(block.split()) for block in re.split(r"\n\s*\n", text.strip())]
    return "\n\n".join(_literal(block) for block in blocks if block)


def _usage(command: Any, ctx: Any, path: str) -> str:
    """``musclecontrib CMD [OPTIONS] ARG ...`` with click's convention for arguments."""
    pieces = [path]
    if any(p.param_type_name == "option" for p in command.get_params(ctx)):
        pieces.append("[OPTIONS]")
    for param in command.params:
        if param.param_type_name != "argument":
            continue
        name = param.name.upper() + ("..." if param.nargs == -1 else "")
        pieces.append(name if param.required else f"[{name}]")
    if hasattr(command, "list_commands"):
        pieces.append("COMMAND [ARGS]...")
    return " ".join(pieces)


def _command_section(command: Any, ctx: Any, path: str, level: int) -> list[str]:
    lines = [f"{'#' * level} `{path}`", ""]
    if command.help:
        lines += [_paragraphs(command.help), ""]
    lines += ["```text", _usage(command, ctx, path), "```", ""]
    arguments, options = [], []
    for param in command.get_params(ctx):
        record = param.get_help_record(ctx)
        if record is None:  # hidden
            continue
        (arguments if param.param_type_name == "argument" else options).append(record)
    if arguments:
        lines += ["| Argument | Description |", "| --- | --- |"]
        for name, help_text in arguments:
            text, extras = _split_extras(help_text or "")
            notes = "".join(f" *({_escape(e)})*" for e in extras)
            lines.append(f"| {_code(name.split()[0].upper())} | {_escape(text)}{notes} |")
        lines.append("")
    if options:
        lines += ["| Option | Description | Default |", "| --- | --- | --- |"]
        for name, help_text in options:
            text, extras = _split_extras(help_text or "")
            default = next((e[len("default: ") :] for e in extras if e.startswith("default: ")), "")
            notes = "".join(f" *({_escape(e)})*" for e in extras if not e.startswith("default: "))
            default_cell = _code(default) if default else ""
            lines.append(f"| {_code(name)} | {_escape(text)}{notes} | {default_cell} |")
        lines.append("")
    return lines


def cli_reference(app: Any | None = None, name: str = "musclecontrib", level: int = 2) -> str:
    """The Markdown reference of every command of ``app`` (default: musclecontrib's).

    Parameters
    ----------
    app
        A ``click.Group`` (or a single ``click.Command``); default :data:`musclecontrib.cli.app`.
    name
        The program name shown in usage lines.
    level
        Heading level of the program's section; each command is one level below.
    """
    import click

    if app is None:
        from musclecontrib.cli import app as musclecontrib_app

        app = musclecontrib_app
    root = app
    ctx = click.Context(root, info_name=name)
    lines = _command_section(root, ctx, name, level)
    commands = root.list_commands(ctx) if hasattr(root, "list_commands") else []
    if commands:
        lines += ["| Command | What it does |", "| --- | --- |"]
        for command_name in commands:
            command = root.get_command(ctx, command_name)
            summary = command.get_short_help_str(limit=200)
            anchor = f"{name}-{command_name}".replace(" ", "-")
            lines.append(f"| [`{command_name}`](#{anchor}) | {_escape(summary)} |")
        lines.append("")
        for command_name in commands:
            command = root.get_command(ctx, command_name)
            sub = click.Context(command, info_name=command_name, parent=ctx)
            lines += _command_section(command, sub, f"{name} {command_name}", level + 1)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, help="write the Markdown here instead of printing it")
    args = parser.parse_args(argv)
    text = cli_reference()
    if args.output is None:
        sys.stdout.write(text)
    else:
        args.output.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
