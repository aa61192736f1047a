# Surface validation (issue 4): topology, geometry, self-intersections, the report, distances and dihedral angles.
target_sources(psmesh_lib PRIVATE surface_topology.cpp surface_geometry.cpp surface_intersections.cpp surface_validation.cpp surface_distance.cpp surface_dihedral.cpp tet_quality.cpp)
