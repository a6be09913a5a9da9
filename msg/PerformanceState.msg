# What marionette_controller is doing. Published (latched) on every change and at 10 Hz.
# state is one of the constants below:
#   idle: no trajectory yet; playing; stopped: by the ~stop service;
#   finished: played to the end, holding the last sample.
# (String constants take the rest of their line, so no comments after them.)
Header header
string IDLE=idle
string PLAYING=playing
string STOPPED=stopped
string FINISHED=finished
string state
float64 time              # s into the performance
float64 duration          # s, length of the loaded performance (0 if none)
uint32 completed          # performances played to the end since the node started
