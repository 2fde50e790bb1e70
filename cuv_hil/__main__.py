import sys

from cuv_hil.cli import main

sys.exit(main())
