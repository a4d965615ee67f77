# Filled by the geometry component.
