"""The results website: ``activegrasp bench report RESULTS --html DIR`` writes a static site that opens from disk.

    activegrasp bench report results/paper100 --html site/                     # the page, in seconds
    activegrasp bench report results/paper100 --html site/ --trials 37         # + trial 37's views, every method
    activegrasp bench report results/paper100 --html site/ --thumbnails 2 --thumbnail-methods random+ebm fisherrf+ebm

``DIR/index.html`` holds everything the page needs inline (its CSS, its script and the data as JSON); the plots
and the view thumbnails lie beside it (``DIR/plots/``, ``DIR/thumbs/``). No server, no network and no CDN: the
folder can be opened with a browser or published as it is. What it shows, per protocol version (records of
different protocol hashes or package versions are shown apart, never merged):

* the leaderboard (sortable): SR with its Wilson interval, Drop / Fail / Invalid / Error, ECE, seconds per trial,
  host; the protocol hash and version above it;
* the paired-test matrix (exact McNemar, ``benchmarks.summaries.paired_comparisons``) as a heat map of SR
  differences, with p-values and the smallest detectable difference; the SR and reliability plots;
* every trial, every method's outcome, reason and p_S, filterable by outcome and by "methods disagree"; for the
  trials that were re-rendered (:mod:`benchmarks.site.thumbnails`; ``--thumbnails N``: the first N trials where
  the methods disagree; ``--trials``: these; drawings of earlier builds are kept and shown), each method's views (colour and depth, the
  target outlined), the candidate cap coloured by the selector's scores and the executed grasp drawn into the
  last view.

Modules: :mod:`.data` (records -> the page's data), :mod:`.thumbnails` (re-running recorded trials and drawing
their views), :mod:`.page` (writing the folder); ``static/`` holds the page's template, style and script.
"""
from .data import SiteError
from .page import SiteConfig, build_site

__all__ = ["SiteConfig", "SiteError", "build_site"]
