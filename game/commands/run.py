"""`shatter run` (being written)."""
from game.errors import UsageError

HELP = "run (not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise UsageError("'shatter run' is not implemented yet")
