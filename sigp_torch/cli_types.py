"""argparse value types shared by the ``sigp`` subcommands (a bad value is argparse's one-line
usage error, exit code 2)."""
import argparse

__all__ = ["positive_int"]


def positive_int(text: str) -> int:
    """An integer >= 1 (``--workers``, ``--repeats``, ``--threads``, ``--episodes``, ...)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value
