# The string-actuator setpoints streamed by marionette_controller: every string's
# control point and length with their rates, now (header.stamp), in header.frame_id.
Header header
marionette_morph/StringState[] strings
