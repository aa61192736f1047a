target_sources(psmesh_lib PRIVATE frames.cpp)
