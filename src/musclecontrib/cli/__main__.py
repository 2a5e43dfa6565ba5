"""``python -m musclecontrib.cli``: the ``musclecontrib`` console script."""

from musclecontrib.cli import main

if __name__ == "__main__":  # pragma: no cover
    main()
