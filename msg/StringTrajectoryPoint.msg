# Every string of the marionette at one instant of a trajectory.
duration time_from_start
marionette_morph/StringState[] strings
