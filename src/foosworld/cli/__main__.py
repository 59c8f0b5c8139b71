import sys

from foosworld.cli import main

sys.exit(main())
