"""``python -m fml_drake``: the ``fml-drake`` command line."""

import sys

from fml_drake.cli import main

sys.exit(main())
