# The assemble stage (METHOD.md §4): static removal, loop pairing and zipper stitching (junctions: arcs and hole
# fills), seam smoothing, union fallback.
target_sources(psmesh_lib PRIVATE remove_static.cpp zipper.cpp junctions.cpp seam_smoothing.cpp union_fallback.cpp mesh_checks.cpp mask_surface.cpp voxel_topology.cpp snap_to_parts.cpp contact_gap.cpp contact_bridges.cpp assemble.cpp assemble_stage.cpp)
