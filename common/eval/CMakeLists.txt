# Filled by the eval component.
