# Filled by the camera component.
