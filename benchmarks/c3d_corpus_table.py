"""Print the corpus table of docs/c3d_reading.md: each file's byte order, reader, plates, result.

Run: PYTHONPATH=src python benchmarks/c3d_corpus_table.py ../shared/data/c3d_corpus
"""

from __future__ import annotations

import sys
from pathlib import Path

from musclecontrib.errors import MuscleContribError
from musclecontrib.inspection import inspect_trial, read_for_inspection
from musclecontrib.io.c3d_structure import check_structure

_ORDER = {84: "Intel", 85: "DEC", 86: "SGI/MIPS"}


def main(folder: str) -> None:
    print("| file | byte order, storage | reader | plates (TYPE) | markers × frames @ Hz | inspect |")
    print("| --- | --- | --- | --- | --- | --- |")
    for path in sorted(p for p in Path(folder).iterdir() if p.suffix.lower() == ".c3d"):
        order = "-"
        try:
            layout = check_structure(path, path.read_bytes())
            order = f"{_ORDER[layout.processor]}, {'float' if layout.is_float else 'int'}"
        except MuscleContribError:
            pass
        try:
            report = inspect_trial(read_for_inspection(path))
        except MuscleContribError as error:
            cause = str(error).split(": ", 1)[-1][:90]
            print(f"| {path.name} | {order} | none | - | - | exit 2: {cause} |")
            continue
        plates = ", ".join(str(p["type"]) for p in report["plates"]) or "none"
        isolated = any(n.startswith("structure:") for n in report["notes"])
        reader = report["reader"] + (
            " (after a child-process check)" if isolated and report["reader"] == "ezc3d" else ""
        )
        m = report["markers"]["count"]
        print(
            f"| {path.name} | {order} | {reader} | {plates} | {m} × {report['frames']} @ {report['point_rate_hz']:g} "
            f"| exit 0; best protocol {report['best_protocol']}; {len(report['notes'])} notes |"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/c3d_corpus")
