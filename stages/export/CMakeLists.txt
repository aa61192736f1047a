# The export stage: writes the asset folder through export/ and simulator_adapters/.
target_sources(psmesh_lib PRIVATE export_stage.cpp)
