"""``python -m ado_gym.cli``: the ``ado-gym`` command."""

import sys

from ado_gym.cli import main

sys.exit(main())
