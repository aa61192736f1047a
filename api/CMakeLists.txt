# libpsmesh.so: the C++ API of psmesh/psmesh.h over psmesh_lib (linked in statically, its symbols hidden), installed
# with the CLI, the headers psmesh/psmesh.h needs (the options structs of pipeline/config.h) and a CMake package:
#   find_package(psmesh) -> psmesh::psmesh (the library), psmesh::cli (the psmesh executable), psmesh_add_asset().
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

add_library(psmesh_api SHARED psmesh.cpp)
add_library(psmesh::psmesh ALIAS psmesh_api)
psmesh_target_options(psmesh_api)
set_target_properties(psmesh_api PROPERTIES
  OUTPUT_NAME psmesh EXPORT_NAME psmesh VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_include_directories(psmesh_api PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}> $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/psmesh/detail>)
target_link_libraries(psmesh_api PUBLIC nlohmann_json::nlohmann_json PRIVATE psmesh_lib)
# Only psmesh:: symbols are exported; the static internals (and their copies of CGAL, TetGen glue) stay private.
target_link_options(psmesh_api PRIVATE -Wl,--exclude-libs,ALL)
if(NOT PSMESH_SANITIZE)
  # Every symbol resolved at link time; not under the sanitizers: clang leaves its ASan/UBSan runtime to the program.
  target_link_options(psmesh_api PRIVATE -Wl,--no-undefined)
endif()

# The headers psmesh/psmesh.h includes: pipeline/config.h and the options structs (no Eigen, ITK or CGAL).
set(PSMESH_API_DETAIL_HEADERS
  pipeline/config.h pipeline/console.h pipeline/limits_options.h pipeline/output_options.h pipeline/params.h pipeline/geometry.h
  pipeline/mesh.h pipeline/volume.h export/surface_io.h
  stages/assemble/assemble_options.h stages/assemble/mask_surface_fill.h stages/export/export_options.h
  stages/ingest/ingest_options.h
  stages/preprocess/preprocess_options.h stages/tetrahedralize/tetrahedralize_options.h
  stages/segment/deform_options.h stages/segment/displacement.h stages/segment/quad_sphere.h
  stages/segment/laplacian.h stages/segment/segment_options.h stages/segment/self_intersection.h)
foreach(h ${PSMESH_API_DETAIL_HEADERS})
  get_filename_component(dir ${h} DIRECTORY)
  install(FILES ${PROJECT_SOURCE_DIR}/${h} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/psmesh/detail/${dir})
endforeach()
install(FILES psmesh/psmesh.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/psmesh)

install(TARGETS psmesh_api psmesh EXPORT psmeshTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(PSMESH_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/psmesh)
install(EXPORT psmeshTargets NAMESPACE psmesh:: DESTINATION ${PSMESH_CMAKE_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/psmeshConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/psmeshConfig.cmake INSTALL_DESTINATION ${PSMESH_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/psmeshConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/psmeshConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/psmeshConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/PsmeshAddAsset.cmake DESTINATION ${PSMESH_CMAKE_DIR})
