"""``python -m vcc.cli``: the ``vcc`` command."""
import sys

from vcc.cli.main import main

sys.exit(main())
