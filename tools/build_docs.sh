#!/usr/bin/env bash
# Build the documentation site into site/ (or $1) with every warning an error.
# Needs the docs extra: python3 -m pip install -e ".[docs]".
# The API reference is read from this tree's src/ (mkdocs.yml: paths), and the CLI
# reference is generated from this tree's click command group (tools/mkdocs_hooks.py).
set -euo pipefail
cd "$(dirname "$0")/.."
export NO_MKDOCS_2_WARNING=1  # mkdocs-material's banner about MkDocs 2.0, not a warning of ours
python3 -m mkdocs build --strict --clean --site-dir "${1:-site}"
