"""File formats the service writes: margins as CSV, regions as GeoJSON."""
