"""``python -m musclecontrib``: the command line, as the ``musclecontrib`` script."""

from musclecontrib.cli import main

main()
