"""``python -m experiments.view_scores_figure``: see view_scores_figure.py."""
import sys

from .view_scores_figure import main

sys.exit(main())
