"""The README's Python API block runs as written (it reads ../shared/data)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import PROJECT_ROOT


def _python_api_block() -> str:
    text = (PROJECT_ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Python API") :]
    match = re.search(r"```python\n(.*?)```", section, flags=re.S)
    assert match, "README: no python block in the Python API section"
    return match.group(1)


def test_python_api_block_runs(schreiber_walk: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    if schreiber_walk.parents[2] != PROJECT_ROOT.parent / "shared":
        pytest.skip("the README's paths are ../shared/data next to the repository")
    monkeypatch.chdir(PROJECT_ROOT)
    namespace: dict[str, object] = {}
    block = _python_api_block()
    assert 'Path("out-schreiber")' in block, "README: the Python API block writes to out-schreiber"
    out = tmp_path / "out-schreiber"
    block = block.replace('Path("out-schreiber")', f"Path({str(out)!r})")  # not into the checkout
    exec(compile(block, "README.md (Python API)", "exec"), namespace)  # noqa: S102
    assert (out / "results.nc").is_file() and (out / "summary.json").is_file()
    assert namespace["data"]["peaks_bw"]["tibiofemoral_total"]["value"] > 0  # type: ignore[index]
    contrib = namespace["contrib"]
    assert contrib.support_wrench.shape == (contrib.frames.size, 6)  # type: ignore[attr-defined]
