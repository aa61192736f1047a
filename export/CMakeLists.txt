target_sources(psmesh_lib PRIVATE png.cpp preview.cpp ply.cpp volume_mesh_io.cpp)
