"""The privileged expert: walkable map, geodesic fields, paths, labels, safety score, sampling."""
