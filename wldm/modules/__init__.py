"""Part of wldm: see DESIGN.md (filled in by its own issue)."""
