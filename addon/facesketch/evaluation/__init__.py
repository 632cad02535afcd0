"""Evaluation and benchmarks (``tools/facesketch evaluate`` / ``bench``): the paper's accuracy
protocol (evaluate), the landmark detector's (detect_eval) and the timing tables (bench). Not
shipped in the Blender extension."""
