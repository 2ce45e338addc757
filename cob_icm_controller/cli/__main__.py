"""``python -m cob_icm_controller.cli``: the same as ``cob-icm``."""

import sys

from . import main

sys.exit(main())
