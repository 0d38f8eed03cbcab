import sys

from flexase.cli.main import main

sys.exit(main())
