"""``python -m experiments.ebm_eval``: see ebm_eval.py."""
import sys

from .ebm_eval import main

sys.exit(main())
