# How one skill goal stands. Published on every change of state, and the
# latest goal's status again once a second, so that a status lost on the
# way is made good.

uint8 RUNNING=0
uint8 SUCCEEDED=1
uint8 CANCELLED=2
uint8 STOPPED=3
uint8 FAILED=4

# When the state began: for an end, when the motion ended.
builtin_interfaces/Time stamp
string goal_id
uint8 state
# Why it failed, or a note.
string detail
