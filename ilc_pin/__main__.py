import sys

from ilc_pin.cli import entry

sys.exit(entry())
