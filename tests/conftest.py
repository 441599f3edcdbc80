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
