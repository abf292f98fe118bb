"""Semantic-to-geometric conversion (gate 3): camera model, projection, inflation."""
