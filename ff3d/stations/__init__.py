"""Whole structures: base placement (reach studies over candidate bases), the set cover
of the target by stations, and multi-station coverage with blended seams and one coat.
May import: everything below it (the pipeline, verification and planning included)."""
