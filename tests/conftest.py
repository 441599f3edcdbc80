"""Shared fixtures for the engine tests (overlap, selection, posterior, planner).

Every test that draws random inputs takes ``rng``: a numpy Generator seeded
from the test's own node id, so each test gets its own fresh, reproducible
stream (a failure reproduces exactly; two tests never share inputs).
"""
import os
import zlib

import numpy as np
import pytest
import torch

# The engine's tensors are small: on a 2-core (often shared) machine torch's
# intra-op thread pool costs far more than it gains (measured: a plan takes
# 3 ms on one thread vs 30-60 ms on two under load). Results do not depend on
# it; set SIGP_TEST_THREADS to override.
torch.set_num_threads(int(os.environ.get("SIGP_TEST_THREADS", "1")))


@pytest.fixture
def rng(request) -> np.random.Generator:
    seed = zlib.crc32(request.node.nodeid.encode())
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


@pytest.fixture
def train_tiny(tmp_path):
    """``train_tiny(*recipe_yamls) -> Path``: train ``configs/train/tiny.yaml`` with the
    given recipe overrides (paths relative to the repository) in ``tmp_path`` and
    return the exported checkpoint (seconds; needs Lightning)."""
    from pathlib import Path

    pytest.importorskip("lightning")
    from training.cli import main

    root = Path(__file__).resolve().parents[1]

    def run(*recipes: str) -> Path:
        export = tmp_path / "tiny.pt"
        configs = [a for r in ("configs/train/tiny.yaml", *recipes) for a in ("--config", str(root / r))]
        main(args=["fit", *configs, f"--trainer.default_root_dir={tmp_path}",
                   f"--trainer.logger.init_args.save_dir={tmp_path}", f"--model.export_path={export}",
                   "--trainer.enable_progress_bar=false"])
        return export

    return run
