"""``python -m energy.cli``: the ``offcut`` command."""

import sys

from energy.cli import main

sys.exit(main())
