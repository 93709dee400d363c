"""Drivers: prepare specimens and bodies, run the decks, and collect their results.

Each driver module exposes ``register(subparsers)`` that adds its ``rubble`` subcommands.
"""
