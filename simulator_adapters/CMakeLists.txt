# Simulator adapters: material table, SOFA scene, the asset manifest (asset.json) and its JSON Schema (compiled in).
target_sources(psmesh_lib PRIVATE materials.cpp sofa_scene.cpp asset_manifest.cpp)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/asset.schema.json PSMESH_ASSET_SCHEMA)
configure_file(asset_schema.h.in ${CMAKE_BINARY_DIR}/generated/psmesh/asset_schema.h @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS asset.schema.json)
