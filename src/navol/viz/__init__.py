"""Top-down maps, camera overlays and videos."""
