import sys

from mbd.cli import main

sys.exit(main())
