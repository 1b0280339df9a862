# A skill the executor installed while running (its load_skill service). It takes effect at
# the skill's next start, never mid-skill; with the JSON a bag says exactly which skill ran.

# Sim time of the newest state the executor had seen when it installed the skill.
builtin_interfaces/Time stamp
# Skill id.
string skill
# Content hash of the skill (sha256 of its canonical JSON, first 16 hex digits), and the one it replaces.
string version
string previous_version
# The skill as JSON (the format of policies/skills/*.json).
string skill_json
