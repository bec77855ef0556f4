"""Balance regions: dense and adaptive estimation, margins against a region, and their outputs."""
