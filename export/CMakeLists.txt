target_sources(psmesh_lib PRIVATE atomic_file.cpp png.cpp preview.cpp ply.cpp volume_mesh_io.cpp abaqus_inp.cpp surface_io.cpp gltf_frame.cpp gltf.cpp gltf_colours.cpp draco_encode.cpp)
