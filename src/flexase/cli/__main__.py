import sys

from flexase.cli.main import main

if __name__ == "__main__":  # worker processes of a local Dask cluster import this module again
    sys.exit(main())
