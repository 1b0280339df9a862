# How one skill of a task ended.

# Skill id.
string skill
# True when the skill's success detector fired.
bool success
# Control steps the skill ran, entry move included.
uint32 steps
