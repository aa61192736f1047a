find_package(benchmark REQUIRED)
file(GLOB PSMESH_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${PSMESH_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  psmesh_target_options(${name})
  target_link_libraries(${name} PRIVATE psmesh_lib benchmark::benchmark)
endforeach()
# bench_segment_cases runs the psmesh CLI on ../shared/data (see its header comment).
set(PSMESH_BENCH_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Real evaluation cases for bench_segment_cases")
# bench_segment_trajectory does the same with the meshes of every iteration (accuracy along the deformation),
# bench_seed_robustness with the seeds moved at random (how much the result depends on the clicks),
# bench_assemble_stability runs psmesh assemble with the seeds moved by hundredths of a millimetre (how stable the
# path and the surface are).
foreach(name bench_segment_cases bench_segment_trajectory bench_seed_robustness bench_assemble_stability)
  target_compile_definitions(${name} PRIVATE PSMESH_CLI_PATH="$<TARGET_FILE:psmesh>"
                                             PSMESH_DATA_DIR="${PSMESH_BENCH_DATA_DIR}")
  add_dependencies(${name} psmesh)
endforeach()
# bench_tetrahedralize compares TetGen with CGAL's Mesh_3 on the same surface.
target_link_libraries(bench_tetrahedralize PRIVATE CGAL::CGAL)
# bench_soak runs the pipeline through the C++ API (libpsmesh.so), as a build tool would.
target_link_libraries(bench_soak PRIVATE psmesh_api)
