# Filled by the io component.
