"""``python -m sigp_torch.sim simulate|demo ...`` = ``sigp simulate|demo ...``."""

import sys

from ..cli import main

sys.exit(main())
