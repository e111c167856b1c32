"""``python -m fiberpost.cli``: the command line, as the ``fiberpost`` script runs it."""

from . import main

main()
