# Result of one task run, published once when the task ends.

# stamp = the control step the task ended.
std_msgs/Header header
# Task name.
string task
# Number of skills completed in order (the paper's metric).
uint32 completed
# One outcome per skill attempted, in task order.
SkillOutcome[] skills
# False when the run saw rejected or foreign messages and cannot be trusted.
bool trusted
