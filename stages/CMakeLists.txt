add_subdirectory(ingest)
add_subdirectory(preprocess)
add_subdirectory(segment)
target_sources(psmesh_lib PRIVATE registry.cpp)
