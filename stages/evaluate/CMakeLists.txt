# Evaluation against reference masks: SLIVER07 overlap and surface-distance metrics.
target_sources(psmesh_lib PRIVATE metrics.cpp)
