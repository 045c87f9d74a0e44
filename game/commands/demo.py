"""`shatter demo` (being written)."""
from game.errors import UsageError

HELP = "demo (not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise UsageError("'shatter demo' is not implemented yet")
