# Filled by the datasets component.
