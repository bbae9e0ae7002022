import sys

from vehicle_stack.cli import main

sys.exit(main())
