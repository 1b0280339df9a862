# One state observation of a SAC-Q scene (stacking, assembly). A bag alone rebuilds the
# trajectories: observation T -> action T -> rewards T -> observation T+1.

# Sim time of the state.
builtin_interfaces/Time stamp
uint32 episode
uint32 step
# Reset seed of the episode (bags of many robots merge by it); -1 = not known.
int64 seed
# The scene's state vector.
float64[] state
