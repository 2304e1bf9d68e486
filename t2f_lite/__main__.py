"""`python -m t2f_lite ...`: see t2f_lite.cli."""
import sys

from .cli import main

sys.exit(main())
