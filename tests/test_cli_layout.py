"""The command line is one thing: every ``sigp`` command's arguments are defined
in ``sigp_torch/cli/`` (read from the source with ``ast``), nowhere else, and the
``python -m`` entry points run ``sigp`` itself."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

import sigp_torch
from sigp_torch.cli import build_parser

ROOT = Path(sigp_torch.__file__).resolve().parent
DEFINING = {"add_argument", "add_parser", "add_subparsers", "add_argument_group", "add_mutually_exclusive_group",
            "ArgumentParser"}


def _argument_definitions(path):
    """(line, name) of every call that defines arguments or parsers in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
            if name in DEFINING:
                out.append((node.lineno, name))
    return out


def test_the_finder_sees_argument_definitions(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import argparse\np = argparse.ArgumentParser()\np.add_argument('--x')\nq.add_argument_group('g')\n")
    assert _argument_definitions(f) == [(2, "ArgumentParser"), (3, "add_argument"), (4, "add_argument_group")]


def test_arguments_are_defined_only_in_the_cli_package():
    cli = ROOT / "cli"
    inside = {p: _argument_definitions(p) for p in cli.glob("*.py")}
    assert sum(len(v) for v in inside.values()) > 80  # the real definitions were found there
    outside = {str(p.relative_to(ROOT)): d for p in ROOT.rglob("*.py") if cli not in p.parents
               for d in [_argument_definitions(p)] if d}
    assert outside == {}


def _subcommands(parser):
    (action,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return action.choices


def test_sigp_has_every_command():
    assert list(_subcommands(build_parser())) == ["plan", "benchmark", "train", "simulate", "demo", "tune",
                                                  "unwinnable", "evaluate", "export", "convert"]


@pytest.mark.parametrize("module,command", [("sigp_torch.export", "export"), ("sigp_torch.evaluate", "evaluate"),
                                            ("sigp_torch.convert", "convert"), ("sigp_torch.sim", None),
                                            ("sigp_torch.sim.unwinnable", "unwinnable"), ("sigp_torch.cli", None),
                                            ("sigp_torch", None)])
def test_python_m_entry_points_run_sigp(module, command):
    res = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-m", module, "--help"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    want = f"usage: sigp {command}" if command else "usage: sigp [-h]"
    assert res.stdout.startswith(want), res.stdout[:200]
    if command:  # the same help as sigp's own subcommand
        own = subprocess.run([sys.executable, "-m", "sigp_torch.cli", command, "--help"],
                             capture_output=True, text=True, timeout=300)
        assert own.stdout == res.stdout
