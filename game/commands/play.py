"""`shatter play` (being written)."""
from game.errors import UsageError

HELP = "play (not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise UsageError("'shatter play' is not implemented yet")
