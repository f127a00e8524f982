"""``python -m quadswarm_cli``: the ``quadswarm`` command."""

from quadswarm_cli.cli import main

main()
