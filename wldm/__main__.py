import sys

from wldm.cli import main

if __name__ == "__main__":
    sys.exit(main())
