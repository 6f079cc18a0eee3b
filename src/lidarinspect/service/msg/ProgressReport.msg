# lidarinspect_msgs/ProgressReport: seed 001's comparison message (reference file, prediction file,
# class names, counts, colours), grown by what it named as future work: completion % and deviation.
# One entry per class of the comparison (those in the design or the scan) in every per-class array. `lidarinspect ros-node` builds this type at run time
# (no catkin build needed); copy this file into a catkin package to use it from C++.
Header header
string reference_file
string prediction_file
string[] class_names
string[] colors                # '#rrggbb'
uint32[] reference_counts
uint32[] prediction_counts
bool[] present
string[] missing_classes
float32[] completion_pct       # per class; NaN where the class was not observable
float32 overall_completion_pct # area-weighted over the observable elements
uint32 elements_built
uint32 elements_partial
uint32 elements_missing
uint32 elements_unobserved
uint32 extra_objects
float32 deviation_mean         # metres, scan to design
float32 deviation_p95
float32 registration_fitness   # NaN when the scan was not registered
float32 registration_rmse
string json                    # the whole progress.json
