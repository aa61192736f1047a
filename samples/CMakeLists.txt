target_sources(psmesh_lib PRIVATE phantom.cpp write_phantom.cpp)
