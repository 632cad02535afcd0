"""Model building (``tools/facesketch build-model``): the template and the training set from the
open data (template, makehuman, ict, dataset), the 83 landmarks' placement (landmark_picker),
the landmark detector's rendered sketch sets and its training (sketches, detector_training), the
head assets and the expression table (head_assets, expression_table), the runtime bundle
(bundle_writer) and the wheels and extension zip (package). Not shipped in the Blender
extension: the runtime (:mod:`facesketch.core`) reads only what these write."""
