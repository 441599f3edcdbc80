"""``python -m sigp_torch.cli`` = ``sigp``."""
import sys

from . import main

sys.exit(main())
