import sys

from vmast.cli import main

sys.exit(main())
