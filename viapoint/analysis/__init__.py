"""Movement analysis of pen data: speed minima, filtering, normalized profiles (below learning, which uses it)."""
