"""Sub-commands of the ``oac-drake`` CLI; each module defines ``register(subparsers)``."""
