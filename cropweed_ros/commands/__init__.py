"""The ``cropweed`` subcommands, one module each (:data:`cropweed_ros.cli.COMMANDS`).

A command module parses its options (``add_arguments``, without importing torch, so that ``--help``
stays fast) and wires the library layers below it in ``run``; no library module imports a command.
"""
