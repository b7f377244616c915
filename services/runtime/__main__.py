"""`python -m services.runtime` runs the toy service (see services/runtime/toy.py)."""

import sys

from .toy import main

sys.exit(main())
