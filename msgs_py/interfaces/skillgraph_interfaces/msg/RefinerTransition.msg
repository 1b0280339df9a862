# One refiner decision as an off-policy learner's transition, published once it ends.
# With the observation (/ee_pose, /gripper_camera/image_raw at obs_stamp) and the delta
# (/skill/param_delta stamped obs_stamp) it fills a replay buffer from a bag.

# Index of the environment worker, the episode and the decision within it.
uint32 env
uint32 episode
uint32 decision
# Skill the decision refined.
string skill
# Reset seed of the episode.
int64 episode_seed
# Sparse reward of the decision.
float64 reward
# The skill ended (success or failure) vs the episode was cut (still bootstraps).
bool terminated
bool truncated
bool success
# Control steps the decision held (16 but at a skill's end).
uint32 control_steps
# Sim time of the observation the decision was taken in, and of the next one.
builtin_interfaces/Time obs_stamp
builtin_interfaces/Time next_obs_stamp
