"""`shatter fracture` (being written)."""
from game.errors import UsageError

HELP = "fracture (not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise UsageError("'shatter fracture' is not implemented yet")
