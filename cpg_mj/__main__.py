import sys

from cpg_mj.cli import main

sys.exit(main())
