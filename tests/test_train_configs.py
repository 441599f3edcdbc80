"""The training YAMLs are one recipe plus overrides: ``base.yaml`` (and, for the
tests, the standalone ``tiny.yaml``) hold the recipe; every other file under
``configs/train`` names only a fold's own keys (its split or sources, output
folder, exported file) or a recipe variant's one change. Read as YAML, no Lightning."""
from pathlib import Path

import pytest
import yaml

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "train"
RECIPES = {"base.yaml", "tiny.yaml"}


def _leaves(tree, prefix=""):
    if isinstance(tree, dict):
        out = {}
        for k, v in tree.items():
            out.update(_leaves(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: tree}


def _overrides():
    return sorted(p for p in CONFIGS.rglob("*.yaml") if p.name not in RECIPES or p.parent != CONFIGS)


def test_the_finder_flattens_nested_keys():
    assert _leaves({"a": {"b": 1, "c": [1, 2]}, "d": None}) == {"a.b": 1, "a.c": [1, 2], "d": None}


@pytest.mark.parametrize("path", _overrides(), ids=lambda p: str(p.relative_to(CONFIGS)))
def test_an_override_file_names_only_its_own_keys(path):
    keys = _leaves(yaml.safe_load(path.read_text()))
    assert keys and len(keys) <= 10, sorted(keys)
    allowed = ("trainer.default_root_dir", "trainer.logger.init_args.save_dir", "model.export_path",
               "model.fixed_parameters", "model.planner.init_args.config.",
               "model.planner.init_args.proposer.init_args.", "data.")
    stray = [k for k in keys if not k.startswith(allowed)]
    assert stray == [], f"{path.name} repeats the recipe: {stray}"
    assert not any(k.endswith("class_path") for k in keys)


def test_the_standalone_tiny_recipe_keeps_the_base_geometry():
    base, tiny = (yaml.safe_load((CONFIGS / f).read_text()) for f in ("base.yaml", "tiny.yaml"))
    assert tiny["model"]["planner"]["init_args"]["config"] == base["model"]["planner"]["init_args"]["config"]
    assert tiny["model"]["planner"]["class_path"] == base["model"]["planner"]["class_path"]
    assert tiny["trainer"]["logger"] == {"class_path": base["trainer"]["logger"]["class_path"],
                                         "init_args": {"save_dir": "out/train/tiny", "name": "csv"}}
