# The sequencer's view of a task, published at every control step it judged: the lockstep
# handshake (the executor computes step t's target once it has progress(t)).

# stamp = the control step judged (sim time); frame_id unused.
std_msgs/Header header
# Task name (e.g. "ABCD").
string task
# Skill active from this step on; "" once the task is over.
string active_skill
# Position of active_skill in the task, 0-based; -1 once the task is over.
int32 skill_index
# Number of skills in the task.
uint32 skill_count
# Control steps the active skill has run so far.
uint32 step
# "running" or "done".
string state
# The skill that ended at this step ("" when none did) and whether it succeeded: what a
# refiner needs to close its last transition (reward, terminated vs truncated).
string ended_skill
bool ended_success
# True while the active skill makes its entry move into its basin (not GMR).
bool entering
