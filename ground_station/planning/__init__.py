"""Planning: the visible walls, the constellations, the tour, the teams and sorties (pure library code)."""
