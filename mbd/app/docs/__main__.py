import sys

from mbd.app.docs.write import main

sys.exit(main())
