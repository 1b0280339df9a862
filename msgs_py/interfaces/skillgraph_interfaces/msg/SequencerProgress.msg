# The sequencer's view of a task, published at each control step it judged.

# stamp = the control step judged; frame_id unused.
std_msgs/Header header
# Task name (e.g. "ABCD").
string task
# Skill active from this step on ("" when no skill is active).
string active_skill
# Index of active_skill in the task, 0-based.
uint32 skill_index
# Number of skills in the task.
uint32 skill_count
# Steps the active skill has run so far.
uint32 step
# One word: "running", "succeeded", "failed", "timeout", "done".
string status
# True while an entry move brings the robot into the skill's basin.
bool entering
