"""Sub-commands of the ``hapticrig`` CLI, one module per command family.

Each public module defines ``register(subparsers)``; modules whose names start
with ``_`` hold shared helpers.
"""
