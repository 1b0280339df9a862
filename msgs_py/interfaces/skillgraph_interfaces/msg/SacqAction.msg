# The action the actor took at step `step`, with its behaviour probability b(a|s) (what
# the Retrace critic needs off-policy).

# Sim time of the state it was taken in.
builtin_interfaces/Time stamp
uint32 episode
uint32 step
# Intention whose policy acted.
string intention
# Discrete action index and b(a|s).
uint32 index
float64 probability
