"""SynVA-P1, the procedural model: centerlines, healthy vessel, ostium, aneurysm, assembly."""
