"""The one place navigation methods are registered. A new method is one module (a function of
the `base.Method` shape) plus one line here; NavParams (the pipeline's `method`) and `gliderlog
evaluate --methods` take their names from `METHODS`."""

from __future__ import annotations

from gliderlog.nav.methods import linear, smoother, surface
from gliderlog.nav.methods.base import Correction, Method

__all__ = ["METHODS", "Correction", "Method"]

# in the order evaluate lists them (the reference first)
METHODS: dict[str, Method] = {
    "linear": linear.correct,
    "surface": surface.correct,
    "smoother": smoother.correct,
}
