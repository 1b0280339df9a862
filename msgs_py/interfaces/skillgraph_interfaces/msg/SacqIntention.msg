# The intention the scheduler chose for step `step` of an episode.

# Sim time of the state it was chosen in.
builtin_interfaces/Time stamp
uint32 episode
uint32 step
# Name of the chosen intention (e.g. "stack").
string name
# The scheduler's probability of each intention, in the scene's intention order.
float64[] probabilities
