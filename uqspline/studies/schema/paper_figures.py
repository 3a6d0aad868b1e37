"""Tables of ``kind = "paper_figures"`` studies."""
from __future__ import annotations

from uqspline.studies.schema import Field, Table

TABLES = {
    "paper_figures": Table({
        "variants": Field("strings", doc="model-form variants to compute (names of "
                                         "uqspline.studies.kinds.paper_figures.VARIANTS; default all)"),
    }, doc="[paper_figures]: which model-form variants"),
}
