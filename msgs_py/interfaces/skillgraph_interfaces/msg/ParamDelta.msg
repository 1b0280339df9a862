# A refinement of one skill's GMM parameters, published by the skill refiner.
# The layout is the one of skillgraph.wire.delta: n_components blocks of
# fields_per_component values each, component-major.

# Control step (sim time) the delta was computed for.
builtin_interfaces/Time stamp
# Id of the skill the delta applies to (e.g. "open_drawer").
string skill
# Flat delta, len(delta) == n_components * fields_per_component.
float64[] delta
# Number of GMM components K.
uint32 n_components
# Values per component (10 in skillgraph: see skillgraph.skills.refinement.N_FIELDS).
uint32 fields_per_component
