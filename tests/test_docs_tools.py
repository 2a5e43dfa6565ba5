"""The documentation site's tools: the CLI reference written from the click group
(tools/cli_reference.py) and the MkDocs hook that turns links leaving docs/ into text
(tools/mkdocs_hooks.py). The site itself is built, strictly, by tools/build_docs.sh."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

import click
import pytest

from musclecontrib.cli import app

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, PROJECT_ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cli_reference_lists_every_command_option_and_default():
    text = _tool("cli_reference").cli_reference()
    root = app
    ctx = click.Context(root, info_name="musclecontrib")
    commands = root.list_commands(ctx)
    assert {"inspect", "kinematics", "analyse", "batch", "export", "report", "geometry", "demo"} <= set(commands)
    for name in commands:
        command = root.get_command(ctx, name)
        section = text.split(f"`musclecontrib {name}`\n", 1)[1].split("\n### ", 1)[0]
        assert f"musclecontrib {name} " in section or f"musclecontrib {name}\n" in section  # usage line
        for param in command.params:
            if param.param_type_name == "argument":
                assert f"| `{param.name.upper()}` |" in section, (name, param.name)
                continue
            flag = param.opts[0]
            row = next((line for line in section.splitlines() if line.startswith(f"| `{flag}")), None)
            assert row is not None, (name, flag)
            if (
                param.show_default is not False
                and isinstance(param.default, (int, float, str))
                and not isinstance(param.default, bool)
                and param.default != ""
            ):
                assert row.rstrip().endswith(f"| `{param.default}` |"), (name, flag, row)


def test_cli_reference_escapes_markdown_and_html():
    text = _tool("cli_reference").cli_reference()
    # help texts with <trial>, R_/L_ and '*_ST.c3d' must not become HTML tags or emphasis
    assert "OUT/&lt;trial&gt;\\_right" in text
    assert "<trial>" not in re.sub(r"`[^`]*`", "", text)
    assert "--sto / --no-sto" in text  # a boolean flag pair, as --help shows it
    assert "*(required)*" in text


def test_cli_reference_writes_a_file(tmp_path):
    out = tmp_path / "cli.md"
    assert _tool("cli_reference").main(["--output", str(out)]) == 0
    assert out.read_text(encoding="utf-8").startswith("## `musclecontrib`")


def test_links_leaving_docs_become_text_and_missing_files_warn(tmp_path, caplog):
    pytest.importorskip("mkdocs")
    hooks = _tool("mkdocs_hooks")
    root = tmp_path / "repo"
    docs = root / "docs"
    (docs / "sub").mkdir(parents=True)
    (root / "src").mkdir()
    (root / "src" / "mod.py").write_text("")
    page = docs / "sub" / "page.md"
    markdown = (
        "See [the module](../../src/mod.py#L3), [a page](../other.md), [web](https://example.org),\n"
        "[`../../src/mod.py`](../../src/mod.py), [spec](../../../shared/METHOD.md) and [gone](../../src/gone.py).\n"
        "`[code](../../src/mod.py)` stays.\n\n```text\n[fenced](../../src/mod.py)\n```\n"
    )
    with caplog.at_level("WARNING"):
        out = hooks._rewrite_outside_links(markdown, page, docs, root, "sub/page.md")
    assert "the module (`src/mod.py`)" in out
    assert "[a page](../other.md)" in out  # inside the site: left to MkDocs' validation
    assert "[web](https://example.org)" in out
    assert "`src/mod.py`, spec (`../shared/METHOD.md`)" in out  # outside the repository: not checked
    assert "gone (`src/gone.py`)" in out
    assert "`[code](../../src/mod.py)`" in out and "[fenced](../../src/mod.py)" in out
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "src/gone.py" in warnings[0]


def test_sphinx_roles_become_links_to_the_objects_they_name():
    griffe = pytest.importorskip("griffe")
    roles = _tool("griffe_sphinx_roles")
    pkg = griffe.load(
        "musclecontrib",
        search_paths=[str(PROJECT_ROOT / "src")],
        extensions=griffe.load_extensions(roles.SphinxRoles()),
    )
    text = pkg["io"]["read_trial"].docstring.value
    assert ":func:" not in text
    assert (
        '<autoref identifier="musclecontrib.io.c3d.read_c3d" optional>'
        "<code>musclecontrib.io.c3d.read_c3d</code></autoref>"
    ) in text
    # a name re-exported by a package links to where it is defined; ~ shows the last part
    doc = roles.SphinxRoles()._rewrite(
        ":func:`~musclecontrib.contributions.compute_contributions` and :class:`xarray.Dataset`",
        pkg["contributions"],
        pkg.modules_collection,
    )
    assert doc.startswith(
        '<autoref identifier="musclecontrib.contributions.core.compute_contributions" '
        "optional><code>compute_contributions</code></autoref>"
    )
    assert doc.endswith(" and `xarray.Dataset`")  # outside the package: code, no link


def test_rest_definition_lists_become_markdown_ones_outside_item_sections():
    roles = _tool("griffe_sphinx_roles")
    text = (
        "Metrics:\n\n``a``\n    First,\n    two lines.\n``b``\n    Second.\n\nParameters\n----------\nx\n    The x.\n"
    )
    assert roles._definition_lists(text) == (
        "Metrics:\n\n``a``\n:   First,\n    two lines.\n\n``b``\n:   Second.\n\nParameters\n----------\nx\n    The x.\n"
    )


def test_github_style_lists_become_python_markdown_lists():
    pytest.importorskip("mkdocs")
    hooks = _tool("mkdocs_hooks")
    text = "Para:\n- a\n  - b\n    more of b\n  - c\n- d\n\nThe year\n2014. is no list; nor\n```text\n- in code\n```\n"
    assert hooks._github_lists(text) == (
        "Para:\n\n- a\n    - b\n      more of b\n    - c\n- d\n\nThe year\n2014. is no list; nor\n"
        "```text\n- in code\n```\n"
    )
