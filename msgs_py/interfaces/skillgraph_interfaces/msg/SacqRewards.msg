# One reward per intention for step `step`, with the episode boundary.

# Sim time after the step.
builtin_interfaces/Time stamp
uint32 episode
uint32 step
# The scene's intentions, in order; rewards[i] is intentions[i]'s.
string[] intentions
float64[] rewards
bool terminated
bool truncated
