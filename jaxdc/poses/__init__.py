"""poses layer."""
