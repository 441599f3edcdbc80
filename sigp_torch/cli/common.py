"""Arguments shared by several ``sigp`` commands."""

from __future__ import annotations

__all__ = ["add_bag_arguments"]


def add_bag_arguments(parser, *, required: bool = False) -> None:
    """``--bag FILE --topic T [--mapping FILE]`` and the field flags (``sigp evaluate``,
    ``simulate`` and ``convert``), read back by :func:`sigp_torch.data.bags.bag_source_from_args`."""
    from ..data.bags import BUILTIN_MAPPINGS, INDEX_ID, TIME_SOURCES

    g = parser.add_argument_group(
        "robot recordings", "people tracks from a ROS 2 bag or MCAP file, resampled to 0.4 s steps "
        "(frame 10*k at k*0.4 s); flags win over the mapping file, which wins over the built-in "
        f"defaults ({', '.join(BUILTIN_MAPPINGS)})")
    g.add_argument("--bag", required=required, default=None, metavar="FILE",
                   help="rosbag2 directory (sqlite3 or mcap storage), .db3 or .mcap file")
    g.add_argument("--topic", default=None, metavar="T", help="topic with the people (or 'topic' in the mapping)")
    g.add_argument("--mapping", default=None, metavar="FILE",
                   help="YAML/JSON: type, array, id, x, y, time, stamp, period, max_gap, keep, definitions")
    g.add_argument("--msg-type", dest="msg_type", default=None, metavar="TYPE", help="expected message type")
    g.add_argument("--array", default=None, metavar="FIELD", help="field path of the people array")
    g.add_argument("--id", dest="id", default=None, metavar="FIELD",
                   help=f"id field inside an element ({INDEX_ID}: the array position)")
    g.add_argument("--x", dest="x", default=None, metavar="FIELD", help="x field inside an element")
    g.add_argument("--y", dest="y", default=None, metavar="FIELD", help="y field inside an element")
    g.add_argument("--time", choices=TIME_SOURCES, default=None,
                   help="time of a message: header stamp, bag log time, or index * --period")
    g.add_argument("--stamp", default=None, metavar="FIELD", help="stamp field for --time header (header.stamp)")
    g.add_argument("--period", type=float, default=None, metavar="S", help="seconds per message for --time index")
    g.add_argument("--max-gap", dest="max_gap", type=float, default=None, metavar="S",
                   help="no interpolation across gaps longer than this (default 0.6 s)")
