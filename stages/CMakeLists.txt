add_subdirectory(ingest)
add_subdirectory(preprocess)
target_sources(psmesh_lib PRIVATE registry.cpp)
