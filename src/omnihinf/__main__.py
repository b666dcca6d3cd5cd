"""``python -m omnihinf``: the command-line interface (same as ``omnihinf``)."""

from omnihinf.cli import main

main()
