# Filled by the wire-types component.
