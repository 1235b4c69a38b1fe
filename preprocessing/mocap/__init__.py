"""Motion capture -> abdominal-plate kinematics (Remus et al. 2023, §2.4): C3D I/O, synthetic cohort, marker
processing, modified DTW reference curves, polynomial fits, pattern search and the p_i fit.
See docs/abdominal.md."""
