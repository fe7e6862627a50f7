"""``python -m service.cli``: the ``continuum`` command."""

import sys

from service.cli.main import main

sys.exit(main())
