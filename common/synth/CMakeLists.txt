# Filled by the synth component.
