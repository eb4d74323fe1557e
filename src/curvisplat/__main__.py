"""``python -m curvisplat`` runs the command-line tool."""

from .cli import run

run()
