"""exo_core: passive-exoskeleton walking physics (Aoustin & Formal'skii 2018); no ROS imports."""
