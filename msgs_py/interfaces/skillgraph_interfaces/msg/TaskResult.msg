# The result of one task run, published once (latched) when the task ends.

# stamp = the control step the task ended (sim time).
std_msgs/Header header
# Task name.
string task
# Skills completed in order (the paper's metric).
uint32 completed
# One outcome per skill attempted, in task order.
SkillOutcome[] skills
# The step budget of a skill (control steps) and whether the task stops at a failed skill.
uint32 max_steps
bool stop_on_failure
