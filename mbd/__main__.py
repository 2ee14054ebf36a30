import sys

from mbd.app.cli import main

sys.exit(main())
