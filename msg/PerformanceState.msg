# What marionette_controller is doing. Published (latched) on every change and at 10 Hz.
Header header
string IDLE=idle          # no trajectory yet
string PLAYING=playing
string STOPPED=stopped    # stopped by the ~stop service
string FINISHED=finished  # played to the end, holding the last sample
string state
float64 time              # s into the performance
float64 duration          # s, length of the loaded performance (0 if none)
uint32 completed          # performances played to the end since the node started
