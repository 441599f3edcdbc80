"""``sigp train``: the Lightning entry point of the training code (its arguments
are LightningCLI's, read from the training module's classes)."""
import argparse
from pathlib import Path
from typing import List

__all__ = ["add_parsers", "cmd_train", "resolve_config_args"]


def _training_cli():
    """The Lightning entry point: ``sigp_torch.training`` in an install, the repository's ``training``
    in a source checkout (both are the repository's ``training/`` folder)."""
    try:
        from ..training import cli as training_cli
    except ImportError as err:
        if "lightning" in str(err):
            raise ValueError("training needs the train extra: pip install 'sigp-torch[train]'") from None
        try:
            from training import cli as training_cli  # type: ignore[no-redef]
        except ImportError:
            raise ValueError("the training code is not installed (sigp_torch.training is missing)") from None
    return training_cli


def resolve_config_args(argv: List[str]) -> List[str]:
    """``--config NAME`` values that are not files but name a shipped config
    (``train/base.yaml`` or ``configs/train/base.yaml``) become that file's path."""
    from ..resources import bundled

    out = list(argv)
    for i, a in enumerate(out):
        value, prefix = None, ""
        if a == "--config" and i + 1 < len(out):
            continue
        if i > 0 and out[i - 1] == "--config":
            value = a
        elif a.startswith("--config="):
            value, prefix = a.split("=", 1)[1], "--config="
        if value is None or Path(value).is_file():
            continue
        rel = value[len("configs/"):] if value.startswith("configs/") else value
        try:
            shipped = bundled("configs") / rel
        except FileNotFoundError:
            continue
        if shipped.is_file():
            out[i] = prefix + str(shipped)
    return out


def cmd_train(args) -> int:
    rest = list(args.lightning_args)
    if rest and rest[0] == "--":
        rest = rest[1:]
    training_cli = _training_cli()
    training_cli.main(resolve_config_args(rest))
    return 0


def add_parsers(subparsers) -> None:
    """Add ``train`` to the ``sigp`` subparsers."""
    t = subparsers.add_parser("train", help="fit the crowd model with Lightning (LightningCLI: fit/validate, --config)",
                       description="Runs the LightningCLI of the training code with the remaining arguments, "
                       "e.g. 'sigp train fit --config train/base.yaml --config train/zara1.yaml'. A --config "
                       "that is not a file but names a shipped config (train/..., configs/train/...) is "
                       "read from the installed package.")
    t.add_argument("lightning_args", nargs=argparse.REMAINDER, help="arguments for LightningCLI")
    t.set_defaults(func=cmd_train)
