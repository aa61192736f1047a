# The tetrahedralize stage: TetGen 1.5 on the assembled organ surfaces (tetgen_mesh.cpp is the only TU with tetgen.h),
# and the stage itself.
target_sources(psmesh_lib PRIVATE tetgen_mesh.cpp tet_regions.cpp capped_slivers.cpp tetrahedralize_stage.cpp)
