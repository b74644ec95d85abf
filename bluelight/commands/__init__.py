"""The ``bluelight`` subcommands, one module per topic; :data:`bluelight.cli.COMMANDS` registers them.

Each command is a short function over ``core`` whose docstring is its help; the options they share are in
:mod:`bluelight.options`.
"""
