"""``sigp convert``: people tracks of a ROS 2 bag / MCAP file as a ``frame ped x y`` file.

The command (arguments and work) is :mod:`sigp_torch.cli.convert`; ``python -m
sigp_torch.convert`` runs ``sigp convert``.

The tracks are read by :mod:`sigp_torch.data.bags` (the same rows ``sigp evaluate
--bag`` and ``sigp simulate --bag`` use) and resampled to the planner's 0.4 s step:
frame ``10 * k`` is ``k * 0.4`` s after the first message with a person, so the
file loads with the default ``frame_step`` 10 and 0.4 s per step everywhere.
"""
import sys

if __name__ == "__main__":  # pragma: no cover
    from .cli import main as _sigp  # one parser: python -m sigp_torch.convert = sigp convert

    sys.exit(_sigp(["convert", *sys.argv[1:]]))
