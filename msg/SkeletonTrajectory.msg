# A stick figure over time, for drawing the source motion beside the marionette
# (as in the paper's Fig. 4). segments holds pairs of indices into each frame's points.
Header header
string[] point_names
uint32[] segments
marionette_morph/SkeletonFrame[] frames
