"""Evaluation harnesses shared by several models: :mod:`~synva_lite.evaluation.sacs` scores aneurysm
generators (P1, A1, A2) on held-out ostia, the paper's "A1 vs A2" table."""
