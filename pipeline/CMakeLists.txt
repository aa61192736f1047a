target_sources(psmesh_lib PRIVATE
  errors.cpp geometry.cpp volume.cpp seeds.cpp params.cpp progress.cpp stage.cpp isolated.cpp
  config.cpp runner.cpp console.cpp report.cpp sha256.cpp staged_output.cpp resources.cpp limits.cpp text.cpp
  run_cache.cpp run_pipeline.cpp stage_state.cpp stage_state_codec.cpp)
