"""``python -m experiments.calibrate_ebm``: see calibrate_ebm.py."""
import sys

from .calibrate_ebm import main

sys.exit(main())
